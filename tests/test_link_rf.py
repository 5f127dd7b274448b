"""RF physics of link_models.rf against independent formulas, limits and published data."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from link_models import rf
from link_models.media import medium
from world.fluids import FLUIDS

F2G4 = 2.44e9
F40M = 40.68e6


# --- water's permittivity ---------------------------------------------------------------

@pytest.mark.parametrize("t", [0.0, 10.0, 20.0, 25.0, 30.0, 40.0])
def test_static_permittivity_matches_malmberg_maryott(t: float) -> None:
    # Malmberg & Maryott, J. Res. NBS 56 (1956): the CRC Handbook's static permittivity of
    # water, an independent measurement-based fit.
    measured = 87.740 - 0.40008 * t + 9.398e-4 * t**2 - 1.410e-6 * t**3
    assert rf.water_debye_parameters(t).static_permittivity == pytest.approx(measured, rel=0.005)


@pytest.mark.parametrize(("t", "tau_ps"), [(0.0, 17.67), (25.0, 8.27)])
def test_relaxation_time_matches_kaatze(t: float, tau_ps: float) -> None:
    # Kaatze, J. Chem. Eng. Data 34 (1989) 371: measured dielectric relaxation time of water.
    tau = rf.water_debye_parameters(t).relaxation_time_s
    assert tau * 1e12 == pytest.approx(tau_ps, rel=0.03)


def test_permittivity_is_debye_plus_conduction() -> None:
    d = rf.water_debye_parameters(15.0)
    w = 2 * math.pi * F40M
    expect = d.high_frequency_permittivity + (d.static_permittivity
                                              - d.high_frequency_permittivity) / (
        1 + 1j * w * d.relaxation_time_s) - 1j * 4.8 / (w * rf.EPS0_F_M)
    assert rf.water_permittivity(F40M, 4.8, 15.0) == pytest.approx(expect, rel=1e-12)
    # Loss is positive (ε'' > 0) and grows with conductivity.
    assert rf.water_permittivity(F2G4, 0.0).imag < 0
    assert rf.water_permittivity(F2G4, 4.0).imag < rf.water_permittivity(F2G4, 0.0).imag


# --- attenuation -------------------------------------------------------------------------

def _textbook_alpha(freq_hz: float, eps: complex) -> float:
    """α = ω√(μ0ε0ε'/2)·√(√(1 + (ε''/ε')²) − 1) (Pozar, Microwave Engineering, eq. 1.52):
    real arithmetic, an independent route to the same physics."""
    e1, e2 = eps.real, -eps.imag
    w = 2 * math.pi * freq_hz
    x2 = (e2 / e1) ** 2
    # √(1 + x²) − 1 written as x²/(√(1 + x²) + 1), so tiny losses do not cancel away.
    return w * math.sqrt(rf.MU0_H_M * rf.EPS0_F_M * e1 / 2) * math.sqrt(
        x2 / (math.sqrt(1 + x2) + 1))


@pytest.mark.parametrize("freq", [1e3, 1e5, 1e6, F40M, 433e6, F2G4, 5.8e9, 20e9])
@pytest.mark.parametrize("sigma", [0.0, 0.005, 0.02, 0.05, 1.5, 4.8])
@pytest.mark.parametrize("t", [5.0, 20.0, 35.0])
def test_attenuation_matches_closed_form(freq: float, sigma: float, t: float) -> None:
    eps = rf.water_permittivity(freq, sigma, t)
    expect = 8.685889638 * _textbook_alpha(freq, eps)
    assert rf.water_attenuation_db_per_m(freq, sigma, t) == pytest.approx(expect, rel=1e-9)


@pytest.mark.parametrize(("freq", "sigma"), [(F40M, 0.02), (10e6, 0.005), (F40M, 0.05)])
def test_low_loss_limit_holds_for_fresh_water_at_vhf(freq: float, sigma: float) -> None:
    eps = rf.water_permittivity(freq, sigma)
    assert -eps.imag / eps.real < 0.3  # the limit's premise
    full = rf.propagation_constant(freq, eps).real
    assert full == pytest.approx(rf.low_loss_attenuation_np_per_m(freq, eps), rel=0.01)


@pytest.mark.parametrize("freq", [1e3, 1e4, 1e5, 1e6])
def test_good_conductor_limit_holds_for_sea_water_below_a_few_mhz(freq: float) -> None:
    eps = rf.water_permittivity(freq, 4.0, 20.0)
    full = rf.propagation_constant(freq, eps).real
    assert full == pytest.approx(rf.good_conductor_attenuation_np_per_m(freq, 4.0), rel=0.01)
    # The sea-water rule of thumb 0.0345·√f dB/m for σ = 4 S/m, i.e. 8.686·√(π μ0 σ f): a
    # skin depth of 8 m at 1 kHz (Moore, "Radio communication in the sea", IEEE Spectrum 1967).
    assert rf.water_attenuation_db_per_m(freq, 4.0, 20.0) == pytest.approx(
        0.0345 * math.sqrt(freq), rel=0.01)


def test_neither_approximation_holds_across_both_bands() -> None:
    # Why the full form: each limit fails somewhere the vehicle's radios operate.
    for freq, sigma, t in ((F2G4, 4.8, 15.0), (F40M, 1.5, 18.0)):
        eps = rf.water_permittivity(freq, sigma, t)
        full = rf.propagation_constant(freq, eps).real
        gc = rf.good_conductor_attenuation_np_per_m(freq, sigma)
        assert abs(gc / full - 1) > 0.05
    # Brackish water at 40 MHz: the low-loss form is off by a factor of two.
    eps = rf.water_permittivity(F40M, 1.5, 18.0)
    full = rf.propagation_constant(F40M, eps).real
    assert rf.low_loss_attenuation_np_per_m(F40M, eps) / full > 2.0
    # Sea water at 40 MHz is a good conductor to within 3 % only.
    eps = rf.water_permittivity(F40M, 4.8, 15.0)
    full = rf.propagation_constant(F40M, eps).real
    assert 0.005 < rf.good_conductor_attenuation_np_per_m(F40M, 4.8) / full - 1 < 0.03


def _extra_range_for_10_db(start_m: float, alpha_db_per_m: float) -> float:
    """Range gained by 10 dB more power, with spherical spreading in the water."""
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if alpha_db_per_m * mid + 20 * math.log10((start_m + mid) / start_m) < 10.0:
            lo = mid
        else:
            hi = mid
    return lo


def test_attenuation_matches_the_basin_measurements_at_2g4() -> None:
    # HAL hal-01006047 ("2.4 GHz radio transmission measurements in a basin filled with sea
    # water"): at 2.4 GHz and 20 °C, multiplying the emitted power by 10 increases the range
    # by about 3.5 cm in fresh water (range 25 cm) and 1 cm in sea water (4 S/m, range 10 cm).
    fresh = _extra_range_for_10_db(0.25, rf.water_attenuation_db_per_m(2.4e9, 0.0, 20.0))
    sea = _extra_range_for_10_db(0.10, rf.water_attenuation_db_per_m(2.4e9, 4.0, 20.0))
    assert fresh == pytest.approx(0.035, rel=0.15)
    assert sea == pytest.approx(0.010, rel=0.15)


def test_headline_attenuations() -> None:
    # The numbers docs/link_models.md quotes (fresh 0.02 S/m 20 °C, sea 4.8 S/m 15 °C).
    att = {(name, f): rf.attenuation_db_per_m(f, medium(name).permittivity(f))
           for name in ("fresh", "sea") for f in (F40M, F2G4)}
    assert att[("fresh", F40M)] == pytest.approx(3.73, abs=0.02)
    assert att[("sea", F40M)] == pytest.approx(236.6, abs=0.5)
    assert att[("fresh", F2G4)] == pytest.approx(265.6, abs=0.5)
    assert att[("sea", F2G4)] == pytest.approx(1139.8, abs=1.0)


def test_every_fluid_preset_has_an_attenuation() -> None:
    for name in FLUIDS:
        m = medium(name)
        for f in (F40M, F2G4):
            a = rf.attenuation_db_per_m(f, m.permittivity(f))
            assert a >= 0.0
    # Oil is a low-loss dielectric: well under a thousandth of a dB per metre.
    assert rf.attenuation_db_per_m(F2G4, medium("oil").permittivity(F2G4)) < 1e-3
    # Saltier is lossier at both bands.
    for f in (F40M, F2G4):
        order = [rf.attenuation_db_per_m(f, medium(n).permittivity(f))
                 for n in ("fresh", "brackish", "sea")]
        assert order == sorted(order)


def test_attenuation_takes_arrays() -> None:
    freqs = np.array([F40M, F2G4])
    out = rf.water_attenuation_db_per_m(freqs, 0.02, 20.0)
    assert out.shape == (2,)
    assert out[1] == pytest.approx(rf.water_attenuation_db_per_m(F2G4, 0.02, 20.0))
    assert rf.free_space_path_loss_db(F2G4, [1.0, 2.0])[1] - rf.free_space_path_loss_db(
        F2G4, 1.0) == pytest.approx(6.0206, abs=1e-4)


@pytest.mark.parametrize(("args", "match"), [
    ((-1.0, 0.02), "frequency"),
    ((F40M, -0.1), "conductivity"),
    ((F40M, 0.02, 80.0), "temperature"),
    ((math.nan, 0.02), "frequency"),
])
def test_bad_inputs_are_refused_with_the_reason(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rf.water_attenuation_db_per_m(*args)


# --- interface -----------------------------------------------------------------------------

@pytest.mark.parametrize("freq", [1e6, F40M, F2G4])
@pytest.mark.parametrize("sigma", [0.0, 0.02, 1.5, 4.8])
def test_normal_incidence_interface_matches_refractive_index_form(freq: float,
                                                                   sigma: float) -> None:
    # Independent form: with n = √ε, the transmitted power fraction at normal incidence is
    # 4 Re(n)/|1 + n|² (Born & Wolf, for an absorbing second medium).
    n = cmath.sqrt(rf.water_permittivity(freq, sigma))
    t = 4 * n.real / abs(1 + n) ** 2
    assert rf.interface_loss_db(freq, sigma) == pytest.approx(-10 * math.log10(t), rel=1e-9)
    # And the oblique machinery agrees at 0°, for both polarizations.
    eps = rf.water_permittivity(freq, sigma)
    for pol in ("vertical", "horizontal"):
        assert rf.interface_transmission_loss_db(freq, eps, 0.0, pol) == pytest.approx(
            rf.interface_loss_db(freq, sigma), rel=1e-9)


def test_interface_loss_limits() -> None:
    # Lossless dielectric (oil, εr 2.2): T = 4n/(1 + n)².
    n = math.sqrt(2.2)
    t = 4 * n / (1 + n) ** 2
    oil = medium("oil").permittivity(F2G4)
    assert rf.interface_transmission_loss_db(F2G4, oil) == pytest.approx(-10 * math.log10(t),
                                                                         abs=1e-6)
    # Good conductor: T ≈ 4 Re(Zs)/η0 = 4·√(ωε0/(2σ)).
    f, sigma = 1e5, 4.0
    t_gc = 4 * math.sqrt(2 * math.pi * f * rf.EPS0_F_M / (2 * sigma))
    assert 10 ** (-rf.interface_loss_db(f, sigma, 20.0) / 10) == pytest.approx(t_gc, rel=0.01)
    # Fresh water at either band loses about 4.4 dB (|n| ≈ 9), sea water at 40 MHz 12 dB.
    assert rf.interface_loss_db(F40M, 0.02) == pytest.approx(4.43, abs=0.02)
    assert rf.interface_loss_db(F2G4, 0.02) == pytest.approx(4.41, abs=0.02)
    assert rf.interface_loss_db(F40M, 4.8, 15.0) == pytest.approx(12.17, abs=0.05)


def test_oblique_fresnel_conserves_energy_for_a_lossless_dielectric() -> None:
    eps = 2.2
    n = math.sqrt(eps)
    for deg in (0, 20, 45, 70, 85):
        ti = math.radians(deg)
        tt = math.asin(math.sin(ti) / n)
        # Transmission amplitude coefficients (Hecht, Optics): TE and TM (E-field).
        t_te = 2 * math.cos(ti) / (math.cos(ti) + n * math.cos(tt))
        t_tm = 2 * math.cos(ti) / (n * math.cos(ti) + math.cos(tt))
        for pol, t_amp in (("horizontal", t_te), ("vertical", t_tm)):
            power = n * math.cos(tt) / math.cos(ti) * t_amp**2
            assert rf.fresnel_transmission(F2G4, eps, ti, pol) == pytest.approx(power, rel=1e-9)


def test_brewster_angle_and_grazing() -> None:
    eps = 2.2
    brewster = math.atan(math.sqrt(eps))
    assert rf.fresnel_transmission(F2G4, eps, brewster, "vertical") == pytest.approx(1.0,
                                                                                     abs=1e-12)
    # At grazing incidence everything reflects, over any lossy water too.
    water = rf.water_permittivity(F40M, 0.02)
    for pol in ("vertical", "horizontal"):
        assert rf.fresnel_reflection(F40M, water, math.pi / 2, pol) == pytest.approx(-1.0)
        assert rf.fresnel_transmission(F40M, water, math.pi / 2, pol) == pytest.approx(0.0,
                                                                                       abs=1e-12)
    # The lateral-wave floor is Re(1/√ε): about 1/9 for fresh water.
    assert rf.lateral_wave_transmission(water) == pytest.approx(
        (1 / cmath.sqrt(water)).real)
    assert 0.10 < rf.lateral_wave_transmission(water) < 0.12


def test_refraction_follows_snell_and_goes_straight_down_in_conductors() -> None:
    for deg in (10, 45, 80):
        ti = math.radians(deg)
        assert rf.refraction_angle_rad(F2G4, 2.2, ti) == pytest.approx(
            math.asin(math.sin(ti) / math.sqrt(2.2)), rel=1e-9)
    sea = rf.water_permittivity(F40M, 4.8, 15.0)
    assert math.degrees(rf.refraction_angle_rad(F40M, sea, math.radians(89.0))) < 2.0
    fresh = rf.water_permittivity(F40M, 0.02)
    assert math.degrees(rf.refraction_angle_rad(F40M, fresh, math.radians(89.9))) < 6.5
    # The inhomogeneous wave decays by α per metre of depth at normal incidence.
    kz = rf.transmitted_kz(F40M, fresh, 0.0)
    assert abs(kz.imag) == pytest.approx(rf.propagation_constant(F40M, fresh).real)


# --- in air ---------------------------------------------------------------------------------

def test_free_space_path_loss() -> None:
    # The engineering form 20 log d_km + 20 log f_MHz + 32.45 (Rappaport).
    for f, d in ((F2G4, 80.0), (F40M, 10.0), (F2G4, 1000.0)):
        expect = 20 * math.log10(d / 1000) + 20 * math.log10(f / 1e6) + 32.4478
        assert rf.free_space_path_loss_db(f, d) == pytest.approx(expect, abs=1e-3)
    assert rf.free_space_path_loss_db(F2G4, 80.0) == pytest.approx(78.25, abs=0.01)
    with pytest.raises(ValueError, match="distance"):
        rf.free_space_path_loss_db(F2G4, 0.0)


def test_two_ray_coherent_tends_to_plane_earth_far_out() -> None:
    # Horizontal polarization over sea water: Γ ≈ −1 at grazing, so far beyond the crossover
    # distance the loss is 40 log d − 20 log(h1 h2).
    sea = rf.water_permittivity(F2G4, 4.8, 15.0)
    h1, h2, d = 2.0, 1.0, 3000.0
    coh = rf.two_ray_path_loss_db(F2G4, d, h1, h2, sea, "horizontal", "coherent")
    assert coh == pytest.approx(40 * math.log10(d) - 20 * math.log10(h1 * h2), abs=0.5)
    # Near the antennas it oscillates around free space, within +6 dB / deep nulls.
    fs = rf.free_space_path_loss_db(F2G4, math.hypot(20.0, 1.0))
    assert rf.two_ray_path_loss_db(F2G4, 20.0, h1, h2, sea, "horizontal", "coherent") \
        > fs - 6.1


def test_two_ray_envelope_is_smooth_and_monotone() -> None:
    fresh = rf.water_permittivity(F2G4, 0.02)
    d = np.linspace(1.0, 2000.0, 4000)
    env = np.array([rf.two_ray_path_loss_db(F2G4, x, 2.0, 0.3, fresh) for x in d])
    assert np.all(np.diff(env) > 0)
    fspl = rf.free_space_path_loss_db(F2G4, np.hypot(d, 1.7))
    assert np.all(env >= fspl - 1e-9)
    # 40 dB per decade far out.
    a = rf.two_ray_path_loss_db(F2G4, 1000.0, 2.0, 0.3, fresh)
    b = rf.two_ray_path_loss_db(F2G4, 10000.0, 2.0, 0.3, fresh)
    assert b - a == pytest.approx(40.0, abs=0.01)


def test_bullington_minimum_heights() -> None:
    # Vertical polarization over water: h0 ≈ λ√|ε|/(2π), ~10 m at 40 MHz, ~0.18 m at 2.4 GHz.
    for f, lo, hi in ((F40M, 9.0, 12.0), (F2G4, 0.15, 0.20)):
        eps = rf.water_permittivity(f, 0.02)
        assert lo < rf.minimum_effective_height_m(f, eps, "vertical") < hi
        assert rf.minimum_effective_height_m(f, eps, "horizontal") < 0.2


def test_noise_and_error_rates() -> None:
    assert rf.thermal_noise_dbm(1.0) == pytest.approx(-173.98, abs=0.01)
    assert rf.thermal_noise_dbm(1e6, 5.0) == pytest.approx(-108.98, abs=0.01)
    assert rf.ber_noncoherent_bfsk(10.0) == pytest.approx(0.5 * math.exp(-5.0))
    assert rf.ebn0_for_ber_noncoherent_bfsk(rf.ber_noncoherent_bfsk(7.0)) == pytest.approx(7.0)
    ber = rf.ber_for_packet_error_rate(0.5, 466)
    assert rf.packet_error_rate(ber, 466) == pytest.approx(0.5)
    assert rf.packet_error_rate(1e-3, 1000) == pytest.approx(1 - 0.999**1000)
    assert rf.packet_error_rate(0.0, 100) == 0.0
    assert rf.packet_error_rate(1.0, 100) == 1.0
