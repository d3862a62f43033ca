"""The car catalogue: the three cars of the paper's experiments.

Figures from ``docs/sources.md``, "The three cars" (the Webots PROTO
files of the Toyota Prius, BMW X5 and Citroën C-Zero).  Where the reference
gives no figure, the value is a documented assumption (``docs/simulator.md``,
"The cars"):

* steering limit: the Prius and the X5 have Webots' unphysical ±1 rad default;
  picc caps it at :data:`STEER_CAP_RAD` (0.61 rad, 35°, a typical road-wheel
  lock); the C-Zero keeps its own ±0.631 rad;
* braking: the X5's 10.6 m/s² is its "100→0 km/h in 36.5 m"; the Prius, with
  the default brakeCoefficient 700, is taken to brake at the tyre limit of
  9.0 m/s²; the C-Zero's coefficient 580 scales that to 9.0·580/700 = 7.46 m/s²;
* acceleration: the mean acceleration over 0–100 km/h, held constant;
* the reference point is the rear axle; the rear overhang is half the body
  length beyond the wheelbase.

A scenario may add cars (``[cars.NAME]`` tables) with the same fields.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

STEER_CAP_RAD = 0.61           # cap on Webots' ±1 rad default steering limit [rad]
STEER_RATE_RAD_S = 0.4         # CommonRoad's steering-rate limit [rad/s]
ACTUATOR_LAG_S = 0.5           # Plexe's first-order actuation lag τ [s]
STEER_LAG_S = 0.1              # time constant of the steering servo [s]


@dataclass(frozen=True, slots=True)
class Car:
    """One car type: geometry, mass and actuator limits (units in the names)."""

    name: str
    length_m: float
    width_m: float
    wheelbase_m: float
    mass_kg: float
    accel_max_m_s2: float       # acceleration limit (> 0)
    brake_max_m_s2: float       # braking limit (> 0, a deceleration)
    steer_max_rad: float
    steer_rate_max_rad_s: float = STEER_RATE_RAD_S
    accel_lag_s: float = ACTUATOR_LAG_S
    steer_lag_s: float = STEER_LAG_S

    @property
    def rear_overhang_m(self) -> float:
        """Body length behind the rear axle (the reference point) [m]."""
        return (self.length_m - self.wheelbase_m) / 2.0

    @property
    def front_m(self) -> float:
        """Body length ahead of the rear axle [m]."""
        return self.length_m - self.rear_overhang_m


def _mean_accel(seconds_0_100: float) -> float:
    return (100.0 / 3.6) / seconds_0_100


CATALOGUE: Mapping[str, Car] = {
    "prius": Car("prius", 4.30, 1.70, 2.8, 1805 + 4 * 8,
                 accel_max_m_s2=_mean_accel(10.7), brake_max_m_s2=9.0,
                 steer_max_rad=STEER_CAP_RAD),
    "x5": Car("x5", 4.56, 1.73, 2.995, 2000 + 4 * 30,
              accel_max_m_s2=_mean_accel(7.0),
              brake_max_m_s2=(100 / 3.6) ** 2 / (2 * 36.5),
              steer_max_rad=STEER_CAP_RAD),
    "czero": Car("czero", 3.35, 1.50, 2.55, 1200 + 2 * 5 + 2 * 6,
                 accel_max_m_s2=_mean_accel(17.5), brake_max_m_s2=9.0 * 580 / 700,
                 steer_max_rad=0.631),
}

ALIASES: Mapping[str, str] = {
    "toyota_prius": "prius", "bmw_x5": "x5", "citroen_c_zero": "czero", "c_zero": "czero",
    "c-zero": "czero", "citroen_czero": "czero",
}

NUMERIC_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Car) if f.name != "name")
REQUIRED_FIELDS: tuple[str, ...] = ("length_m", "width_m", "wheelbase_m", "mass_kg",
                                    "accel_max_m_s2", "brake_max_m_s2", "steer_max_rad")


def lookup(name: str, extra: Mapping[str, Car] | None = None) -> Car | None:
    """The car called ``name`` (case-insensitive, aliases allowed), or None."""
    key = name.lower()
    if extra and key in extra:
        return extra[key]
    key = ALIASES.get(key, key)
    return CATALOGUE.get(key)


def derive(base: Car, name: str, **values: float) -> Car:
    """A new car type from ``base`` with some fields changed."""
    return replace(base, name=name, **values)
