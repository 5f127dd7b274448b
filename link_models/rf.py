"""RF physics for the vehicle's radios: water, the air-water interface, and paths over water.

Pure functions, SI units, no I/O. Conventions: time dependence exp(+jωt), so a lossy medium
has relative permittivity ε = ε' − jε'' (ε'' ≥ 0) and a wave travels as exp(−γz) with the
propagation constant γ = α + jβ. Powers in dBm, losses in dB (positive = weaker signal).

Scalar functions take and return floats (complex where stated); ``vectorized`` ones also take
numpy arrays (they map the scalar version elementwise). The scalar forms are kept in plain
``math``/``cmath`` because the link budget calls them every time the geometry changes, and
Python scalars are about ten times faster than numpy 0-d arrays there.

Sources (docs/link_models.md has the equations):
- water's Debye relaxation with temperature polynomials: Ulaby & Long, Microwave Radar and
  Radiometric Remote Sensing (2014), pure water;
- lossy-dielectric plane waves, Fresnel coefficients: Stratton, Electromagnetic Theory (1941);
  Balanis, Advanced Engineering Electromagnetics (2012), ch. 4–5;
- Friis free-space loss; plane-earth (two-ray) loss and its crossover distance: Rappaport,
  Wireless Communications (2002) §4.6; ns-2's TwoRayGround model;
- minimum effective antenna height over an imperfect ground (the surface wave): Bullington,
  "Radio propagation fundamentals", Bell Syst. Tech. J. 36 (1957);
- surface roughness (Ament factor): Ament, Proc. IRE 41 (1953);
- noncoherent BFSK: BER = ½ exp(−Eb/2N0) (Proakis, Digital Communications).
"""

from __future__ import annotations

import cmath
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, ParamSpec, cast

import numpy as np

from world.fluids import Fluid

C0_M_S = 299_792_458.0
MU0_H_M = 1.25663706212e-6
EPS0_F_M = 8.8541878128e-12
ETA0_OHM = math.sqrt(MU0_H_M / EPS0_F_M)  # 376.73 Ω
NP_TO_DB = 20.0 / math.log(10.0)  # 8.686 dB per neper
BOLTZMANN_J_K = 1.380649e-23
T0_K = 290.0  # the IEEE reference temperature for noise figures

Polarization = Literal["vertical", "horizontal"]
_P = ParamSpec("_P")


def vectorized(fn: Callable[_P, float]) -> Callable[_P, float]:
    """Let a scalar function take numpy arrays (or lists) too, elementwise. Typed as the
    scalar function it wraps: the array form is for interactive use and the tests, and the
    package's own callers pass numbers."""
    vec = np.vectorize(fn, otypes=[float])

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if any(isinstance(a, (np.ndarray, list, tuple)) for a in (*args, *kwargs.values())):
            return vec(*args, **kwargs)
        return fn(*args, **kwargs)

    return cast("Callable[_P, float]", wrapper)  # for numbers, it is fn


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise ValueError(message)


def _check_frequency(freq_hz: float) -> None:
    _require(math.isfinite(freq_hz) and freq_hz > 0.0,
             f"frequency must be a positive number of hertz, got {freq_hz!r}")


def _check_conductivity(conductivity_s_per_m: float) -> None:
    _require(math.isfinite(conductivity_s_per_m) and conductivity_s_per_m >= 0.0,
             f"conductivity must be >= 0 S/m, got {conductivity_s_per_m!r}")


def _check_temperature(temperature_c: float) -> None:
    # The Debye polynomials are fitted for liquid water, about 0-40 °C (Ulaby & Long); allow a
    # little supercooling and warm water but refuse nonsense rather than extrapolate wildly.
    _require(math.isfinite(temperature_c) and -5.0 <= temperature_c <= 50.0,
             f"water temperature must be within -5..50 °C (the Debye fit's range), "
             f"got {temperature_c!r}")


# --- water: Debye relaxation plus ionic conductivity ----------------------------------------

@dataclass(frozen=True)
class DebyeParameters:
    """Single-Debye relaxation of water: static and optical permittivity, relaxation time."""

    static_permittivity: float
    high_frequency_permittivity: float
    relaxation_time_s: float

    @property
    def relaxation_frequency_hz(self) -> float:
        return 1.0 / (2.0 * math.pi * self.relaxation_time_s)


def water_debye_parameters(temperature_c: float = 20.0) -> DebyeParameters:
    """εs(T), ε∞ and τ(T) of pure water (Ulaby & Long 2014 polynomials, T in °C)."""
    _check_temperature(temperature_c)
    t = temperature_c
    eps_s = 88.045 - 0.4147 * t + 6.295e-4 * t**2 + 1.075e-5 * t**3
    two_pi_tau = 1.1109e-10 - 3.824e-12 * t + 6.938e-14 * t**2 - 5.096e-16 * t**3
    return DebyeParameters(eps_s, 4.9, two_pi_tau / (2.0 * math.pi))


def water_permittivity(freq_hz: float, conductivity_s_per_m: float,
                       temperature_c: float = 20.0) -> complex:
    """Relative complex permittivity ε' − jε'' of water.

    ε = ε∞ + (εs − ε∞)/(1 + jωτ) − jσ/(ωε0): the dipolar (Debye) term of pure water plus the
    ionic conduction of what is dissolved in it. Salt also lowers εs and τ a little (Klein &
    Swift 1977); that is ignored here, since at 40 MHz and 2.4 GHz the σ term dominates sea
    water's loss and the Debye term fresh water's (docs/link_models.md quantifies it).
    """
    _check_frequency(freq_hz)
    _check_conductivity(conductivity_s_per_m)
    d = water_debye_parameters(temperature_c)
    w = 2.0 * math.pi * freq_hz
    debye = d.high_frequency_permittivity + (d.static_permittivity
                                             - d.high_frequency_permittivity) / (
        1.0 + 1j * w * d.relaxation_time_s)
    return complex(debye - 1j * conductivity_s_per_m / (w * EPS0_F_M))


def dielectric_permittivity(freq_hz: float, relative_permittivity: float,
                            conductivity_s_per_m: float = 0.0,
                            loss_tangent: float = 0.0) -> complex:
    """ε' (1 − j tanδ) − jσ/(ωε0): a dielectric with a constant ε' (oil, ground)."""
    _check_frequency(freq_hz)
    _check_conductivity(conductivity_s_per_m)
    _require(math.isfinite(relative_permittivity) and relative_permittivity >= 1.0,
             f"relative permittivity must be >= 1, got {relative_permittivity!r}")
    _require(math.isfinite(loss_tangent) and loss_tangent >= 0.0,
             f"loss tangent must be >= 0, got {loss_tangent!r}")
    w = 2.0 * math.pi * freq_hz
    return complex(relative_permittivity * (1.0 - 1j * loss_tangent)
                   - 1j * conductivity_s_per_m / (w * EPS0_F_M))


@dataclass(frozen=True)
class Dielectric:
    """A homogeneous, non-magnetic medium for radio purposes.

    ``relative_permittivity`` None means water: its ε comes from the Debye model at
    ``temperature_c``. Otherwise ε' is constant (oil, soil) with ``loss_tangent`` on top.
    """

    name: str
    conductivity_s_per_m: float
    temperature_c: float = 20.0
    relative_permittivity: float | None = None
    loss_tangent: float = 0.0

    def __post_init__(self) -> None:
        _check_conductivity(self.conductivity_s_per_m)
        if self.relative_permittivity is None:
            _check_temperature(self.temperature_c)
        else:
            dielectric_permittivity(1e6, self.relative_permittivity, 0.0, self.loss_tangent)

    def permittivity(self, freq_hz: float) -> complex:
        """Relative complex permittivity at ``freq_hz``."""
        if self.relative_permittivity is None:
            return water_permittivity(freq_hz, self.conductivity_s_per_m, self.temperature_c)
        return dielectric_permittivity(freq_hz, self.relative_permittivity,
                                       self.conductivity_s_per_m, self.loss_tangent)


def dielectric_from_fluid(f: Fluid) -> Dielectric:
    """The radio medium of a ``world.fluids`` preset."""
    return Dielectric(f.name, f.conductivity_s_m, f.temperature_c, f.relative_permittivity)


# Dry-to-moist average ground: εr 15, σ 0.005 S/m, the order of ITU-R P.527's "medium dry
# ground" over 10 MHz-3 GHz. Used as the reflecting surface when the path is over land.
GROUND = Dielectric("ground", 0.005, relative_permittivity=15.0)


# --- plane waves in a lossy medium --------------------------------------------------------

def wavenumber_free_space(freq_hz: float) -> float:
    """k0 = 2πf/c (rad/m)."""
    return 2.0 * math.pi * freq_hz / C0_M_S


def propagation_constant(freq_hz: float, relative_permittivity: complex) -> complex:
    """γ = α + jβ = jω√(μ0 ε0 ε) (1/m), with α ≥ 0 the field attenuation in Np/m.

    The full form, valid for any loss: no low-loss or good-conductor approximation.
    """
    _check_frequency(freq_hz)
    k = wavenumber_free_space(freq_hz) * cmath.sqrt(relative_permittivity)  # β − jα
    gamma = 1j * k
    # The principal square root of ε' − jε'' has Im ≤ 0, so α = Re(γ) ≥ 0: a decaying wave.
    return complex(abs(gamma.real), gamma.imag)


def attenuation_db_per_m(freq_hz: float, relative_permittivity: complex) -> float:
    """Power attenuation 8.686·α (dB/m) of a plane wave in a medium of permittivity ε."""
    return NP_TO_DB * propagation_constant(freq_hz, relative_permittivity).real


@vectorized
def water_attenuation_db_per_m(freq_hz: float, conductivity_s_per_m: float,
                               temperature_c: float = 20.0) -> float:
    """Attenuation (dB/m) of a plane wave in water: Debye relaxation plus conductivity.

    Full lossy-dielectric propagation constant, so it holds from fresh water
    at HF (low-loss) to sea water at VLF (good conductor) and at microwave frequencies where
    neither approximation does. Takes numpy arrays too.
    """
    eps = water_permittivity(freq_hz, conductivity_s_per_m, temperature_c)
    return attenuation_db_per_m(freq_hz, eps)


def low_loss_attenuation_np_per_m(freq_hz: float, relative_permittivity: complex) -> float:
    """α ≈ (ω ε0 ε''/2)·√(μ0/(ε0 ε')): the low-loss limit (ε'' ≪ ε'), Np/m. For checks."""
    eps = complex(relative_permittivity)
    sigma_eff = 2.0 * math.pi * freq_hz * EPS0_F_M * -eps.imag
    return sigma_eff / 2.0 * ETA0_OHM / math.sqrt(eps.real)


def good_conductor_attenuation_np_per_m(freq_hz: float, conductivity_s_per_m: float) -> float:
    """α ≈ √(π f μ0 σ) = 1/skin depth: the good-conductor limit (σ ≫ ωε), Np/m. For checks."""
    return math.sqrt(math.pi * freq_hz * MU0_H_M * conductivity_s_per_m)


def skin_depth_m(freq_hz: float, relative_permittivity: complex) -> float:
    """Depth at which the field falls by 1/e (power by 8.686 dB): 1/α (m)."""
    alpha = propagation_constant(freq_hz, relative_permittivity).real
    return math.inf if alpha == 0.0 else 1.0 / alpha


# --- the air-water interface --------------------------------------------------------------

def intrinsic_impedance_ohm(relative_permittivity: complex) -> complex:
    """η = √(μ0/(ε0 ε)) (Ω) of a non-magnetic medium."""
    return ETA0_OHM / cmath.sqrt(relative_permittivity)


def transmitted_kz(freq_hz: float, relative_permittivity: complex,
                   incidence_rad: float) -> complex:
    """Vertical wavenumber in the lower medium for a plane wave from air at ``incidence_rad``.

    Phase matching along the surface fixes kx = k0 sin θi (real); then kz = √(k0²ε − kx²),
    the root that decays downward (Im kz ≤ 0 with exp(−j kz z)). The transmitted wave is
    inhomogeneous: its planes of constant amplitude are parallel to the surface, so it loses
    |Im kz| nepers per metre of depth, whatever the slant (Stratton 1941 §9.8).
    """
    k0 = wavenumber_free_space(freq_hz)
    kx = k0 * math.sin(incidence_rad)
    kz = cmath.sqrt(k0 * k0 * complex(relative_permittivity) - kx * kx)
    return complex(kz.real, -abs(kz.imag))


def refraction_angle_rad(freq_hz: float, relative_permittivity: complex,
                         incidence_rad: float) -> float:
    """True angle of refraction: the direction of the transmitted wave's phase fronts.

    tan ψ = kx / Re(kz). Snell's law with Re√ε in the low-loss case; in a good conductor the
    wave goes nearly straight down whatever the incidence.
    """
    _check_incidence(incidence_rad)
    k0 = wavenumber_free_space(freq_hz)
    kz = transmitted_kz(freq_hz, relative_permittivity, incidence_rad)
    return math.atan2(k0 * math.sin(incidence_rad), kz.real)


def _check_incidence(incidence_rad: float) -> None:
    _require(math.isfinite(incidence_rad) and 0.0 <= incidence_rad <= math.pi / 2.0,
             f"incidence angle must be within 0..π/2 rad, got {incidence_rad!r}")


def fresnel_reflection(freq_hz: float, relative_permittivity: complex, incidence_rad: float,
                       polarization: Polarization = "vertical") -> complex:
    """Reflection coefficient Γ (field) for a wave from air onto a flat medium.

    ``vertical`` is the E field in the plane of incidence (TM, a vertical whip's wave), with
    Γ the ratio of the magnetic fields (Hy is the one field component of TM waves), so a
    two-ray sum adds like fields; ``horizontal`` is TE with Γ for E. At normal incidence TE's
    is (1 − n)/(1 + n) = (η − η0)/(η + η0) and TM's the same with the opposite sign; at
    grazing incidence both go to −1 over any lossy dielectric (the direct and reflected rays
    cancel), and TM over a perfect conductor goes to +1.
    """
    _check_incidence(incidence_rad)
    if polarization not in ("vertical", "horizontal"):
        raise ValueError(f"polarization must be 'vertical' or 'horizontal', got {polarization!r}")
    k0 = wavenumber_free_space(freq_hz)
    kz1 = k0 * math.cos(incidence_rad)
    kz2 = transmitted_kz(freq_hz, relative_permittivity, incidence_rad)
    if polarization == "horizontal":
        return (kz1 - kz2) / (kz1 + kz2)
    eps = complex(relative_permittivity)
    return (eps * kz1 - kz2) / (eps * kz1 + kz2)


def fresnel_transmission(freq_hz: float, relative_permittivity: complex, incidence_rad: float,
                         polarization: Polarization = "vertical") -> float:
    """Fraction of the incident power that crosses the surface: 1 − |Γ|².

    Energy conservation at the boundary (air is lossless), so it holds for a lossy lower
    medium too; at normal incidence it is 1 − |(η − η0)/(η + η0)|² (REFERENCE.md).
    """
    g = fresnel_reflection(freq_hz, relative_permittivity, incidence_rad, polarization)
    return max(0.0, 1.0 - abs(g) ** 2)


def interface_transmission_loss_db(freq_hz: float, relative_permittivity: complex,
                                   incidence_rad: float = 0.0,
                                   polarization: Polarization = "vertical") -> float:
    """−10 log10(1 − |Γ|²): the air→medium interface loss (dB) at ``incidence_rad``."""
    t = fresnel_transmission(freq_hz, relative_permittivity, incidence_rad, polarization)
    return math.inf if t <= 0.0 else -10.0 * math.log10(t)


@vectorized
def interface_loss_db(freq_hz: float, conductivity_s_per_m: float,
                      temperature_c: float = 20.0) -> float:
    """Air→water transmission loss (dB) at normal incidence.

    η = √(μ0/(ε0 ε)), Γ = (η − η0)/(η + η0), loss = −10 log10(1 − |Γ|²). Takes arrays too.
    """
    eps = water_permittivity(freq_hz, conductivity_s_per_m, temperature_c)
    eta = intrinsic_impedance_ohm(eps)
    gamma = (eta - ETA0_OHM) / (eta + ETA0_OHM)
    return -10.0 * math.log10(1.0 - abs(gamma) ** 2)


def lateral_wave_transmission(relative_permittivity: complex) -> float:
    """Fraction of the power flowing along the surface that couples down into the medium.

    Near grazing incidence the ray picture fails (1 − |Γ|² → 0 at 90°) while a real link to a
    submerged antenna runs as the "up-over-down" lateral wave: the field skims the surface
    and leaks straight down. The surface impedance Zs = η0/√ε ties the horizontal E to H
    there, so the downward power density is |H|² Re(Zs) against |H|² η0 flowing along the
    surface: the fraction Re(1/√ε) (King, Owens & Wu, Lateral Electromagnetic Waves, 1992).
    Used as the floor of the slanted-path interface transmission.
    """
    return (1.0 / cmath.sqrt(relative_permittivity)).real


# --- paths in air -------------------------------------------------------------------------

@vectorized
def free_space_path_loss_db(freq_hz: float, distance_m: float) -> float:
    """Friis free-space loss 20 log10(4πd f/c) (dB) between isotropic antennas.

    Valid in the far field; takes arrays too.
    """
    _check_frequency(freq_hz)
    _require(math.isfinite(distance_m) and distance_m > 0.0,
             f"distance must be a positive number of metres, got {distance_m!r}")
    return 20.0 * math.log10(4.0 * math.pi * distance_m * freq_hz / C0_M_S)


def minimum_effective_height_m(freq_hz: float, surface_permittivity: complex,
                               polarization: Polarization = "vertical") -> float:
    """Bullington's minimum effective antenna height h0 over a flat imperfect surface.

    Near the surface the direct and reflected rays cancel (Γ → −1 at grazing) and what is
    left is the surface wave, which behaves as if the antenna stood at least h0 high:
    h0 = λ/(2π|Z|), Z = √(ε − 1) for horizontal, √(ε − 1)/ε for vertical polarization
    (Bullington 1957). Vertical polarization over water gives h0 ≈ λ√|ε|/(2π): about 10 m at
    40 MHz, 0.18 m at 2.4 GHz.
    """
    _check_frequency(freq_hz)
    lam = C0_M_S / freq_hz
    eps = complex(surface_permittivity)
    z = cmath.sqrt(eps - 1.0)
    if polarization == "vertical":
        z = z / eps
    elif polarization != "horizontal":
        raise ValueError(f"polarization must be 'vertical' or 'horizontal', got {polarization!r}")
    return lam / (2.0 * math.pi * abs(z))


def plane_earth_crossover_m(freq_hz: float, height_a_m: float, height_b_m: float) -> float:
    """Distance 4π h_a h_b/λ beyond which the plane-earth loss exceeds the free-space loss."""
    return 4.0 * math.pi * height_a_m * height_b_m * freq_hz / C0_M_S


def ament_roughness_factor(freq_hz: float, rms_height_m: float, grazing_rad: float) -> float:
    """exp(−8 (π σh sin ψ/λ)²): the coherent part left of a reflection from a rough surface."""
    lam = C0_M_S / freq_hz
    g = math.pi * rms_height_m * math.sin(grazing_rad) / lam
    return math.exp(-8.0 * g * g)


TwoRayModel = Literal["envelope", "coherent"]


def two_ray_path_loss_db(freq_hz: float, horizontal_distance_m: float, height_a_m: float,
                         height_b_m: float, surface_permittivity: complex,
                         polarization: Polarization = "vertical",
                         model: TwoRayModel = "envelope", roughness_m: float = 0.0) -> float:
    """Path loss (dB) over a flat surface between antennas at two heights above it.

    ``coherent``: the direct ray plus the ray reflected with the Fresnel coefficient of the
    surface (times Ament's roughness factor), with their phase difference: the lobes and
    nulls a low link over calm water really shows at fixed geometry.

    ``envelope`` (the default, used by the link budget): the smooth curve the lobes ride on,
    as in ns-2's TwoRayGround: free space out to the crossover distance 4π h'_a h'_b/λ, then
    the plane-earth law 40 log d − 20 log(h'_a h'_b), with each height raised to Bullington's
    minimum effective height (h' = |h + j h0|) so an antenna at the waterline still has the
    surface wave. Nulls are left to the fading model: the vehicle's motion, its attitude,
    ripples and frequency hopping smear them, and a deterministic null would make the range
    depend on centimetres of altitude.
    """
    _check_frequency(freq_hz)
    d = horizontal_distance_m
    _require(math.isfinite(d) and d >= 0.0, f"horizontal distance must be >= 0 m, got {d!r}")
    for h in (height_a_m, height_b_m):
        _require(math.isfinite(h) and h >= 0.0, f"antenna height must be >= 0 m, got {h!r}")
    direct = math.hypot(d, height_a_m - height_b_m)
    _require(direct > 0.0, "the two antennas are at the same point")
    fspl = free_space_path_loss_db(freq_hz, direct)
    if model == "envelope":
        h0 = minimum_effective_height_m(freq_hz, surface_permittivity, polarization)
        ha = math.hypot(height_a_m, h0)
        hb = math.hypot(height_b_m, h0)
        if d <= 0.0:
            return fspl
        plane_earth = (40.0 * math.log10(d) - 20.0 * math.log10(ha * hb))
        return max(fspl, plane_earth)
    if model != "coherent":
        raise ValueError(f"two-ray model must be 'envelope' or 'coherent', got {model!r}")
    reflected = math.hypot(d, height_a_m + height_b_m)
    grazing = math.atan2(height_a_m + height_b_m, d)
    gamma = fresnel_reflection(freq_hz, surface_permittivity, math.pi / 2.0 - grazing,
                               polarization)
    gamma *= ament_roughness_factor(freq_hz, roughness_m, grazing)
    k0 = wavenumber_free_space(freq_hz)
    s = 1.0 + gamma * (direct / reflected) * cmath.exp(-1j * k0 * (reflected - direct))
    mag = abs(s)
    return math.inf if mag == 0.0 else fspl - 20.0 * math.log10(mag)


# --- receiver -----------------------------------------------------------------------------

def thermal_noise_dbm(bandwidth_hz: float, noise_figure_db: float = 0.0) -> float:
    """Receiver noise floor kT0B·F in dBm (−174 dBm/Hz at 290 K, plus 10 log B and NF)."""
    _require(math.isfinite(bandwidth_hz) and bandwidth_hz > 0.0,
             f"bandwidth must be > 0 Hz, got {bandwidth_hz!r}")
    return 10.0 * math.log10(BOLTZMANN_J_K * T0_K * bandwidth_hz * 1e3) + noise_figure_db


def ber_noncoherent_bfsk(ebn0_linear: float) -> float:
    """Bit error rate of noncoherent binary FSK in AWGN: ½ exp(−Eb/(2N0))."""
    return 0.5 * math.exp(-0.5 * max(0.0, ebn0_linear))


def ebn0_for_ber_noncoherent_bfsk(ber: float) -> float:
    """Inverse of ``ber_noncoherent_bfsk``: the linear Eb/N0 giving ``ber`` (< 0.5)."""
    _require(0.0 < ber < 0.5, f"bit error rate must be within (0, 0.5), got {ber!r}")
    return -2.0 * math.log(2.0 * ber)


def packet_error_rate(ber: float, bits: int) -> float:
    """1 − (1 − BER)^bits: independent bit errors, any one of them loses the frame."""
    if ber <= 0.0:
        return 0.0
    if ber >= 1.0:
        return 1.0
    return -math.expm1(bits * math.log1p(-ber))


def ber_for_packet_error_rate(per: float, bits: int) -> float:
    """The bit error rate at which a ``bits``-long frame is lost with probability ``per``."""
    _require(0.0 < per < 1.0, f"packet error rate must be within (0, 1), got {per!r}")
    _require(bits > 0, f"frame length must be > 0 bits, got {bits!r}")
    return -math.expm1(math.log1p(-per) / bits)
