"""Every threshold of the impact analysis in one place (:class:`AnalysisLimits`).

The numbers are fixed by the method (``docs/analysis.md``) and validated on synthetic and
measured traces; they are not user settings (those are
:class:`labqc.signal.AnalysisSettings`). ``samples`` are sample periods of the trace, ``σ``
robust noise deviations of the quantity named.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["AnalysisLimits", "LIMITS"]


@dataclass(frozen=True)
class AnalysisLimits:
    """Thresholds of :func:`labqc.signal.analyse_impact`, step by step.

    Attributes
    ----------
    spike_filter : int
        Running-median length of the spike / sensor-error filter [samples].
    spike_sigma : float
        Small-spike filter: a 1-3 sample burst is flagged above this many σ of the second
        difference's residual from its running median [1].
    spike_median : int
        Running-median length of that second difference [samples].
    spike_min_samples : int
        Fewest valid samples for the small-spike filter to run [samples].
    spike_peak_fraction : float
        ... and above this fraction of the largest |median| (the peak deceleration; keeps
        noise-free traces safe) [1].
    spike_residual_fraction : float
        Largest energy fraction of the window left unexplained by the burst template [1].
    spike_quiet_fraction : float
        The samples beside a burst stay below this fraction of its amplitude [1].
    saturation_atol : float
        Relative tolerance of "the same value" in the saturation check [1].
    saturation_speed_percentile : float
        Percentile of |dx/dt| taken as the trace's typical high speed [%].
    saturation_speed_fraction : float
        A flat run entered faster than this fraction of that speed is clipping [1].
    saturation_lookback : int
        Samples before a flat run over which the entry speed is measured [samples].
    range_end_fraction : float
        Positions within this fraction of the calibrated range of its ends count as
        saturated [1].
    sensor_reserve : float
        Reserve of the sensor's output beyond its measuring range, each side, as a fraction
        of the range (ILD: -1 %..101 %) [1].
    pilot_duration : float
        Pilot smoothing window [s].
    pilot_min_window : int
        ... at least this many samples [samples].
    pilot_order : int
        Polynomial order of the pilot smoothing.
    pilot_min_windows : int
        The trace must hold this many pilot windows of valid samples [1].
    min_window : int
        Smallest odd smoothing window of the pilot and the automatic window [samples].
    contact_sigma : float
        The turning point's deceleration must exceed the free-run level by this many σ of
        the pilot deceleration [1].
    contact_level_sigma, contact_level_fraction : float
        The contact is where the pilot deceleration exceeds max(σ-multiple, fraction of the
        peak) [1].
    guard_samples : int
        Samples beyond half a pilot window kept between the contact and the free runs
        [samples].
    free_median_samples : int
        Samples of pilot deceleration whose median is the free-run level [samples].
    free_level_sigma, free_level_fraction : float
        A free run keeps its pilot deceleration within max(σ-multiple, fraction of the peak)
        of that level [1].
    free_speed_fraction : float
        ... and its speed above this fraction of the speed at its end (excludes the launch
        and a sled at rest) [1].
    friction_measure_factor : int
        The friction is measured (not assumed) from a free run of at least this many times
        ``min_free_samples`` [1].
    departure_sigma : float
        The trace departs from a free run where it stays this many σ below it ... [1]
    departure_run : int
        ... for this many valid samples [samples].
    departure_exclude_before, departure_exclude_after : int
        Samples next to a departure left out when the free run before / after is refitted
        [samples].
    refit_passes : int
        Refits of each free run without the samples near its departure.
    free_run_noise_factor : float
        A constant-deceleration free run leaves residuals within this factor of the pilot
        noise ... [1]
    free_run_slack : float
        ... plus this [m].
    position_floor : float
        Smallest position noise, velocity and deceleration noise used as a divisor (m, m/s,
        m/s²).
    onset_terms, separation_terms : int
        Power-law terms of the departure fits at onset and separation.
    surface_sigma : float
        The surface reference is consistent with the onset fit within this many σ ... [1]
    surface_samples : float
        ... plus this [samples].
    onset_model_error : float
        Model error of the power-law onset fit (synthetic Hertz / Hunt–Crossley traces)
        [samples].
    onset_warn_samples : float
        An onset uncertain by more than this is reported [samples].
    onset_p_bounds : (float, float)
        Admissible exponents of the onset departure ``s^p`` (sphere or paraboloid on a
        linear viscoelastic specimen: 3 to 3.5 in theory; margin for the two-term fit).
    onset_model_error_rel : float
        Without a surface reference, a model error of the onset of this fraction of the
        contact time in quadrature (the departure law misplaces a soft onset by a time of
        the contact's scale: 0.1-0.2 ms at 5 kHz on the 100 mm block, where the sample
        floor alone left u_max covered 76 %).
    onset_sensitivity_fraction : float
        Without a surface reference the onset is fitted again over this fraction of the
        loading the main fit uses; the change of t0 enters its uncertainty (the model
        error of the power-law departure, which the fit statistics do not see).
    onset_elastic_p : float
        ... and again with the exponent held at this value (the instantaneous-elastic
        Hertz departure s^3.5); that change of t0 enters too (p and t0 trade off).
    separation_p_bounds : (float, float)
        Admissible exponents of the separation departure ``s^p`` (equal: the exponent is
        fixed). The contact force of a sphere or paraboloid vanishes at separation as
        s^1.5 (an elastic-like unloading of the last contact: measured s^1.46-1.58 on a
        LOG half-space impact), so the departure grows as s^3.5. A free exponent trades
        off with the separation time along a flat valley: p 5 with the separation 30
        samples late fitted as well as p 3.5 at the truth (5 kHz, a soft separation whose
        last 30 samples are within the noise of the free run).
    separation_p_std : float
        Standard uncertainty of that exponent, a normal prior in the separation time's
        uncertainty [1]: the force's local exponent over the last 5-20 % of the contact is
        1.43-1.74 on the five laws' impacts of the coverage benchmark (1.49-1.55 over the
        last 1-5 %), so the fitted window's effective p lies in 3.43-3.74: a rectangle of
        half-width 0.25 about 3.5, std 0.25/sqrt(3).
    separation_model_error : float
        Model error of the separation fit at the sampling's scale [samples] (the
        departure time's resolution where the fit statistics vanish, a noise-free trace)
        ... Measured on the coverage benchmark's tuning sets 0-4 (1000 traces, exponent
        held at 3.5): beyond the fit statistics the separation error is 0-0.25 ms at
        1.2 kHz (0-0.3 samples), and at 5 kHz 0.15-0.42 ms, which the relative term below
        covers; the 1-sample floor before (0.83 ms at 1.2 kHz) kept t_contact 98-100 %
        covered at rms z 0.38-0.64 there.
    separation_model_error_rel : float
        ... in quadrature with this fraction of the contact time: the one-term departure
        law misplaces a soft separation by a time of the contact's scale, not the
        sampling's (0.45 ms bias at 1.2 and 5 kHz alike in benchmarks/uncertainty_coverage.py).
    separation_pilot_error : float
        Uncertainty of the pilot separation when the fit fails [samples].
    rebound_stop_fraction : float
        The rebound free run ends where the speed falls below this fraction of the rebound
        speed [1].
    window_contact_fraction : float
        Longest automatic window as a fraction of the contact [1] ...
    window_max_floor : int
        ... at least this [samples] ...
    window_trace_fraction : float
        ... and at most this fraction of the valid samples [1].
    window_order_margin : int
        Windows have at least order + this many samples [samples].
    window_sensitivity_min : int
        Smallest odd window of the upper sensitivity window [samples].
    min_feature_samples : int
        Fewest samples in the contact for the features [samples].
    array_margin : int
        Smallest margin of the reported arrays beyond the contact [samples].
    t_u_resolution, t_a_resolution : float
        Resolution terms of the t_u and t_a uncertainties [samples] (t_u: only where the
        deceleration at t_u is not positive; otherwise the velocity noise over that
        deceleration is t_u's noise term).
    friction_fraction : float
        Check ``friction_small``: friction within this fraction of a_max [1].
    max_penetration_ratio : float
        Check ``small_penetration``: u_max/R at most this (Hertz range) [1].
    min_contact_samples : int
        Check ``contact_resolved``: the contact spans at least this [samples].
    min_sample_rate : float
        Check ``plausible_scales``: sample rate at least this [Hz] ...
    v_plausible : (float, float)
        ... impact velocity within this [m/s] ...
    max_contact_time : float
        ... and contact time at most this [s].
    """

    # preparation
    spike_filter: int = 15
    spike_sigma: float = 12.0
    spike_median: int = 9
    spike_min_samples: int = 13
    spike_peak_fraction: float = 0.5
    spike_residual_fraction: float = 0.2
    spike_quiet_fraction: float = 0.5
    saturation_atol: float = 1e-12
    saturation_speed_percentile: float = 95.0
    saturation_speed_fraction: float = 0.05
    saturation_lookback: int = 3
    range_end_fraction: float = 1e-3
    sensor_reserve: float = 0.01
    # pilot smoothing, contact location
    pilot_duration: float = 0.010
    pilot_min_window: int = 7
    pilot_order: int = 2
    pilot_min_windows: int = 3
    min_window: int = 5
    contact_sigma: float = 8.0
    contact_level_sigma: float = 6.0
    contact_level_fraction: float = 0.02
    guard_samples: int = 2
    # free runs
    free_median_samples: int = 24
    free_level_sigma: float = 6.0
    free_level_fraction: float = 0.02
    free_speed_fraction: float = 0.5
    friction_measure_factor: int = 2
    departure_sigma: float = 4.0
    departure_run: int = 3
    departure_exclude_before: int = 2
    departure_exclude_after: int = 3
    refit_passes: int = 2
    free_run_noise_factor: float = 2.0
    free_run_slack: float = 1e-9
    position_floor: float = 1e-12
    # onset and separation
    onset_terms: int = 2
    separation_terms: int = 1
    surface_sigma: float = 3.0
    surface_samples: float = 2.0
    onset_model_error: float = 0.5
    onset_warn_samples: float = 0.5
    onset_p_bounds: tuple[float, float] = (2.5, 5.0)
    onset_sensitivity_fraction: float = 0.85
    onset_elastic_p: float = 3.5
    onset_model_error_rel: float = 0.002
    separation_p_bounds: tuple[float, float] = (3.5, 3.5)
    separation_p_std: float = 0.144
    separation_model_error: float = 0.25
    separation_model_error_rel: float = 0.005
    separation_pilot_error: float = 4.0
    rebound_stop_fraction: float = 0.2
    # smoothing window and features
    window_contact_fraction: float = 0.8
    window_max_floor: int = 7
    window_trace_fraction: float = 0.5
    window_order_margin: int = 2
    window_sensitivity_min: int = 3
    min_feature_samples: int = 3
    array_margin: int = 5
    t_u_resolution: float = 0.1
    t_a_resolution: float = 0.5
    # validity checks
    friction_fraction: float = 0.05
    max_penetration_ratio: float = 0.2
    min_contact_samples: int = 10
    min_sample_rate: float = 100.0
    v_plausible: tuple[float, float] = (1e-3, 20.0)
    max_contact_time: float = 5.0


#: The limits the analysis uses.
LIMITS = AnalysisLimits()
