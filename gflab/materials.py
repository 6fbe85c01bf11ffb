"""Physical properties of everything gflab simulates, in one place: object density and mass bounds, friction.

- Objects: :data:`NOMINAL_DENSITY` (kg/m³ of the outer volume; household objects are mostly hollow or light: a
  cereal box, a plastic bottle, a can weigh 150-600 kg/m³ of their outer volume) with masses clipped to
  [:data:`MIN_MASS_KG`, :data:`MAX_MASS_KG`] — used for synthetic scenes' true masses, for objects without a mass and
  for objects rebuilt from a point cloud.
- Friction (static = dynamic; PhysX averages the two materials in contact): :data:`OBJECT_FRICTION` and
  :data:`ROBOT_FRICTION` are the nominal 0.5 the grasp labels assume (:class:`gflab.sim.judge.ReplayConfig` presets
  may override them), :data:`TABLE_FRICTION` 0.5.
- Restitution: 0 everywhere (PhysX materials are created with restitution 0).
"""

NOMINAL_DENSITY = 400.0
MIN_MASS_KG = 0.02
MAX_MASS_KG = 1.0
OBJECT_FRICTION = 0.5
ROBOT_FRICTION = 0.5
TABLE_FRICTION = 0.5


def nominal_mass(volume_m3: float) -> float:
    """Mass (kg) of an object of outer volume ``volume_m3``: volume × density within the bounds."""
    return float(min(max(volume_m3 * NOMINAL_DENSITY, MIN_MASS_KG), MAX_MASS_KG))
