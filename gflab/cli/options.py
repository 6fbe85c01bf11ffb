"""Option types shared by the commands, each declared once, and the command-line choices built from the library's
own Literals (so a choice added to the library appears on the command line without a second list).

Only light library modules (the standard library and numpy) are imported here, so ``gflab --help`` stays fast.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Any, Optional, get_args

import typer

from gflab.data.factory import DatasetKind, DepthKind, ImageDepthKind, SplitKind
from gflab.data.synth.captures import CaptureKind
from gflab.data.synth.generate import CameraKind, CatalogueName, ObjectSplit, RendererName, SceneKind
from gflab.pipeline import DEFAULT_TOP_K
from gflab.sim.judge import PhysicsName


def choices(name: str, literal: Any) -> type[Enum]:
    """A ``str`` Enum named ``name`` whose members are the values of the ``Literal`` type ``literal`` (typer needs an
    Enum for a choice; the values stay the library's)."""
    return Enum(name, {v: v for v in get_args(literal)}, type=str)  # type: ignore[return-value]


Dataset = choices("Dataset", DatasetKind)
Depth = choices("Depth", DepthKind)
ImageDepth = choices("ImageDepth", ImageDepthKind)
Split = choices("Split", SplitKind)
Physics = choices("Physics", PhysicsName)
Scene = choices("Scene", SceneKind)
Camera = choices("Camera", CameraKind)
Renderer = choices("Renderer", RendererName)
Catalogue = choices("Catalogue", CatalogueName)
Objects = choices("Objects", ObjectSplit)
CaptureScene = choices("CaptureScene", CaptureKind)

PHYSICS_HELP = ("Replay physics: nominal (mu 0.5, masses from volume x density, the retreat carried out) or lenient "
                "(mu 0.8, no retreat; the earlier settings).")
TOP_K_HELP = ("How many 6-DoF grasp candidates to keep, report and try in planning, best first (the detector decodes "
              "up to 4x as many image grasps to find them).")
WEIGHTS_HELP = ("Model checkpoint (default: the shipped GraspFormer), or a parameter-free baseline: geometric.")

PhysicsOpt = Annotated[Physics, typer.Option("--physics", help=PHYSICS_HELP)]  # type: ignore[valid-type]
TopKOpt = Annotated[int, typer.Option("--top-k", min=1, help=TOP_K_HELP)]
WeightsOpt = Annotated[Optional[Path], typer.Option("--weights", help=WEIGHTS_HELP)]
JsonOpt = Annotated[Optional[Path], typer.Option("--json", help="Write results JSON here.")]
KeepOpt = Annotated[Optional[Path], typer.Option("--keep", help="Keep the scenes and runs in this folder "
                                                 "(default: a temporary folder, removed at the end).")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed (the same seed repeats the run).")]
TrialsOpt = Annotated[int, typer.Option("--trials", min=1, help="Replay the executed grasp this many times, "
                                        "perturbed from the second on (object poses, friction, masses, tcp "
                                        "offset); 1 = one exact replay.")]
AnalyticOpt = Annotated[bool, typer.Option("--analytic/--no-analytic", help="Also candidates through each "
                                           "object's centre of mass across its axes (--no-analytic: the detector's "
                                           "grasps alone, to measure a detector).")]
VerifyOpt = Annotated[int, typer.Option("--verify", min=0, help="Replay the best K candidates that plan, perturbed "
                                        "(--verify-trials each), in the scene rebuilt from the capture and execute "
                                        "the one with the most successes; 0 = off. Costs about K x trials replays.")]
VerifyTrialsOpt = Annotated[int, typer.Option("--verify-trials", min=1, help="Perturbed replays per verified "
                                              "candidate.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace a non-empty output folder (by default "
                                            "gflab refuses to write into one).")]

#: Defaults of the shared options, named once.
PHYSICS_DEFAULT = Physics("nominal")  # type: ignore[call-arg]
TOP_K_DEFAULT = DEFAULT_TOP_K
