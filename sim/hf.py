"""What the HF carrier costs: a signal's carrier-attributable part, and the carrier's copper
loss, iron loss and torque ripple.

Signals are per-tick arrays (time along axis 0, one column per motor), SI units, sampled at
T_s; ``phase`` is the controller's carrier phase (rad) of each tick, the phase whose sine the
tick's d-axis command carries (trace key ``carrier_phase``).

- **Slow part removed** (``carrier_hf``): with m(n) the trailing mean of the last M samples
  (M = metrics.carrier_ma_length: M samples span a whole number of carrier periods, 25 at
  100 µs and 1.2 kHz), x_hf(n) = x(n) − m(n) − (M − 1)/2 · (m(n) − m(n − 1)). It keeps the
  carrier and its harmonics exactly (m is blind to them) and removes an affine trend exactly
  (m lags a ramp by (M − 1)/2 samples; m(n) − m(n − 1) is its slope). Causal; it needs M
  samples of history.
- **Carrier-attributable part** (``harmonics``): synchronous demodulation with the carrier's own
  phase: over a window of L ticks spanning a whole number of carrier periods (L a multiple of
  M), c_h = (2/L) Σ x_hf e^{−jhφ} for the harmonics h = 1..H, so that the carrier part is
  Σ_h Re{c_h e^{jhφ}} (the basis is orthogonal over such a window: these are the
  least-squares amplitudes) and its mean square is Σ_h |c_h|²/2. Content not coherent with the
  carrier (sensor noise through the current loop, load transients) averages out: white noise
  of power σ² leaves ≈ 2H σ²/L in it.
- **Copper loss** of the carrier: 1.5 R_s (ms(i_d,c) + ms(i_q,c)) in W (Park is amplitude
  invariant, hence 1.5), from the true rotor-frame currents.
- **Iron loss** of the carrier (``MotorPars.iron``; None: not modelled): the HF flux of
  harmonic h has the amplitude ψ_h = sqrt((L_d |c_d,h|)² + (L_q |c_q,h|)²) (nominal, unsaturated
  inductances); its flux density in the teeth is B_h = B_at_psi_f · ψ_h / ψ_f (the magnet flux
  ψ_f makes B_at_psi_f there); the laminations lose, per kg, the Bertotti sum
  k_h f B^α + k_e (f B)² + k_ex (f B)^1.5 at f = h f_h (params.IronLossPars documents the
  coefficients and their source). The carrier's small flux rides on the magnet's bias; minor
  loops there lose somewhat more hysteresis loss than this centred-loop formula gives.
- **Torque ripple** of the carrier: the peak-to-peak over one carrier pattern (the last M ticks
  of the window) of the carrier-attributable torque, reconstructed from its harmonics.
"""

from __future__ import annotations

import numpy as np

from pirlhfi.sim.errors import ParameterError, finite_array
from pirlhfi.sim.params import IronLossPars, MotorPars

__all__ = ["carrier_hf", "copper_loss", "harmonics", "harmonics_of", "iron_loss"]
__all__ += ["iron_loss_density"]
__all__ += ["mean_square", "torque_pp"]


def carrier_hf(x, M: int) -> np.ndarray:
    """Causal HF part of x (M + K, N) for its last K samples, (K, N): see the module docstring.
    Exact nulling of any signal of period dividing M samples plus an affine trend."""
    a = finite_array(x, "x", 2)
    k = a.shape[0] - M
    if M < 2 or k < 1:
        raise ParameterError(
            f"x: needs M = {M} >= 2 samples of history and >= 1 more, got {a.shape}"
        )
    cs = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    m = (cs[M:] - cs[:-M]) / M  # trailing means ending at samples M-1 .. M+K-1
    return a[M:] - m[1:] - 0.5 * (M - 1) * (m[1:] - m[:-1])


def harmonics(x_hf, phase, n_harm: int, L: int, ends) -> np.ndarray:
    """Carrier harmonics c_h (complex, (H, S, N)) of x_hf over the windows [e − L, e) for each
    end index e in ends (S,); x_hf, phase: (K, N) over the same ticks; L must span a whole
    number of carrier periods (the caller's duty, see the module docstring)."""
    return harmonics_of((x_hf,), phase, n_harm, L, ends)[0]


def harmonics_of(signals, phase, n_harm: int, L: int, ends) -> list[np.ndarray]:
    """harmonics() of several signals (K, N) on the same ticks and carrier phase, one array
    each: the basis e^{−jhφ} is computed once for all of them (the same numbers)."""
    xs = [finite_array(x, "x_hf", 2) for x in signals]
    ph = finite_array(phase, "phase", 2)
    e = np.asarray(ends, dtype=np.int64)
    for x in xs:
        if x.shape != ph.shape:
            raise ParameterError(f"harmonics: x_hf {x.shape} and phase {ph.shape} differ")
    if not (isinstance(n_harm, int) and n_harm >= 1):
        raise ParameterError(f"harmonics: n_harm must be an integer >= 1, got {n_harm!r}")
    if e.size and (e.min() < L or e.max() > ph.shape[0]):
        raise ParameterError(f"harmonics: windows of {L} ticks ending at {e} exceed {ph.shape[0]}")
    out = [np.empty((n_harm, e.size, ph.shape[1]), dtype=np.complex128) for _ in xs]
    zero = np.zeros((1, ph.shape[1]))
    for h in range(1, n_harm + 1):
        basis = np.exp(-1j * h * ph)
        for x, c in zip(xs, out, strict=True):
            cs = np.concatenate([zero, np.cumsum(x * basis, 0)])
            c[h - 1] = (2.0 / L) * (cs[e] - cs[e - L])
    return out


def mean_square(c: np.ndarray) -> np.ndarray:
    """Mean square of the carrier part with harmonic amplitudes c (H, ...): Σ_h |c_h|² / 2."""
    return 0.5 * np.sum(np.abs(c) ** 2, axis=0)


def copper_loss(c_d: np.ndarray, c_q: np.ndarray, R_s) -> np.ndarray:
    """Carrier copper loss (W) from the harmonics (H, ..., N) of the true i_d, i_q (A) and R_s
    (Ω, scalar or (N,))."""
    return 1.5 * np.asarray(R_s, dtype=np.float64) * (mean_square(c_d) + mean_square(c_q))


def iron_loss_density(f, B, iron: IronLossPars) -> np.ndarray:
    """Bertotti iron loss per kg (W/kg) at frequency f (Hz) and flux-density amplitude B (T)."""
    f, B = np.asarray(f, dtype=np.float64), np.abs(np.asarray(B, dtype=np.float64))
    fb = f * B
    return iron.k_h * f * B**iron.alpha + iron.k_e * fb**2 + iron.k_ex * fb**1.5


def iron_loss(c_d: np.ndarray, c_q: np.ndarray, motor: MotorPars, f_h: float) -> np.ndarray:
    """Carrier iron loss (W) from the harmonics (H, ..., N) of the true i_d, i_q (A); zeros when
    the motor has no iron-loss model (motor.iron is None)."""
    c_d, c_q = np.asarray(c_d), np.asarray(c_q)
    if motor.iron is None:
        return np.zeros(c_d.shape[1:])
    psi = np.sqrt((motor.L_d * np.abs(c_d)) ** 2 + (motor.L_q * np.abs(c_q)) ** 2)
    B = motor.iron.B_at_psi_f * psi / motor.psi_f
    f = f_h * np.arange(1, c_d.shape[0] + 1).reshape((-1,) + (1,) * (c_d.ndim - 1))
    return motor.iron.mass * np.sum(iron_loss_density(f, B, motor.iron), axis=0)


def torque_pp(c_t: np.ndarray, phase_tail: np.ndarray) -> np.ndarray:
    """Peak-to-peak (N·m), (S, N), of the carrier-attributable torque Σ_h Re{c_h e^{jhφ}}
    (c_t (H, S, N)) over the ticks of phase_tail (S, M, N): one carrier pattern per window."""
    c = np.asarray(c_t)
    ph = np.asarray(phase_tail, dtype=np.float64)
    wave = np.zeros(ph.shape)
    for h in range(1, c.shape[0] + 1):
        wave += np.real(c[h - 1][:, None, :] * np.exp(1j * h * ph))
    return np.max(wave, axis=1) - np.min(wave, axis=1)
