"""The VCM cascade's entries in a gains file (:mod:`stagectl.tuning.gains_file`).

The cascade of :class:`~stagectl.stages.vcm_xy.gains.CascadeGains` is registered as the
gains-file controller structure ``"cascade"``: its numeric fields with their units
(:data:`CASCADE_UNITS`), the observer's entries a file may lack
(:data:`CASCADE_OPTIONAL`) and the text fields written to ``[meta]``
(:data:`CASCADE_TEXT`); :mod:`stagectl.stages.vcm_xy.gains` registers the format with
its builder (:func:`~stagectl.stages.vcm_xy.gains.cascade_gains`).

Examples
--------
>>> from stagectl.tuning.gains_file import gains_format
>>> gains_format("cascade").units["Kp"]
'V/m'
"""

from __future__ import annotations

from ...tuning.gains_file import GainsFile

__all__ = ["CASCADE_UNITS", "CASCADE_OPTIONAL", "CASCADE_TEXT", "cascade_file"]

#: unit of every numeric :class:`~stagectl.stages.vcm_xy.gains.CascadeGains` field
CASCADE_UNITS = {
    "Ka": "V/(m/s^2)", "KF": "V", "Kv": "V*s/m", "Kv0": "1", "Kv1": "1", "Kp": "V/m",
    "KI": "V/(m*s)", "Ki": "A/V", "Kcp": "V/A", "Kci": "V/(A*s)", "position_rate": "Hz",
    "current_rate": "Hz", "velocity_filter": "s", "I_max": "A", "u_max": "V",
    "friction_linear_zone": "m/s", "feedforward_lead": "s", "Kb_ff": "V*s/m",
    "stribeck_velocity": "m/s", "static_ratio": "1", "Kpc": "V/m", "move_time": "s",
    "profile_voltage": "V", "U_supply": "V",
    "force_psd": "N^2*s", "disturbance_psd": "N^2/s", "coil_velocity_var": "(m/s)^2",
    "breakaway_rate": "N/s", "stick_velocity": "m/s", "stick_band": "m",
    "state_bandwidth": "rad/s", "state_link_damping": "1",
    "state_integral_ratio": "1", "link_coil_bandwidth": "rad/s", "link_coil_damping": "1",
    "link_velocity_crossover": "rad/s", "link_coil_integral_ratio": "1",
    "link_breakaway_share": "1", "link_stick_persist": "s", "link_force_filter": "s",
    "link_overshoot_shrink": "1", "link_table_damping": "1", "link_slip_band": "m",
    "link_park_delay": "s",
}
#: the in-loop observer's and the Y position loops' entries: optional when reading
#: (files written before the observer was tunable, or before the position loop was
#: recorded, run without them)
CASCADE_OPTIONAL = ("force_psd", "disturbance_psd", "coil_velocity_var", "breakaway_rate",
                    "stick_velocity", "stick_band", "state_bandwidth",
                    "state_link_damping", "state_integral_ratio", "link_coil_bandwidth",
                    "link_coil_damping", "link_velocity_crossover", "link_coil_integral_ratio",
                    "link_breakaway_share", "link_stick_persist", "link_force_filter",
                    "link_overshoot_shrink", "link_table_damping", "link_slip_band",
                    "link_park_delay")
#: the entries of the Y state and link position loops (written with those loops only)
_POSITION_LOOP_ENTRIES = ("state_bandwidth", "state_link_damping", "state_integral_ratio",
                          "link_coil_bandwidth", "link_coil_damping", "link_velocity_crossover",
                          "link_coil_integral_ratio", "link_breakaway_share",
                          "link_stick_persist", "link_force_filter", "link_overshoot_shrink",
                          "link_table_damping", "link_slip_band", "link_park_delay")
#: text fields of the cascade, written to ``[meta]`` (estimators, observer form, stiction,
#: and the structure of the position loop: ``position_loop``, ``"cascade"`` when absent)
CASCADE_TEXT = ("velocity_feedback", "velocity_estimator", "friction_compensation",
                "observer_form", "disturbance_model", "stiction", "position_loop")


def cascade_file(gains, stage: str, *, meta=None, tuning=None, verified=None) -> GainsFile:
    """A :class:`~stagectl.tuning.gains_file.GainsFile` of
    :class:`~stagectl.stages.vcm_xy.gains.CascadeGains` ``gains``.

    Parameters
    ----------
    gains : CascadeGains
        The gains.
    stage : str
        ``"vcm-x"`` or ``"vcm-y"``.
    meta, tuning, verified : dict, optional
        The non-parameter tables.
    """
    # the Y position loops' entries only with those loops (a cascade file as before)
    d = {k: getattr(gains, k) for k in CASCADE_UNITS
         if gains.position_loop != "cascade" or k not in _POSITION_LOOP_ENTRIES}
    d.update({k: getattr(gains, k) for k in CASCADE_TEXT})
    return GainsFile("cascade", stage, d, dict(meta or {}), dict(tuning or {}), dict(verified or {}))
