"""N independent PMSM drives (machine + inverter + sensors) stepped one control period at a time.

Per ``step`` (one T_s, one numba call over all motors, TILE motors at a time):
1. The inverter turns the applied duties (the ones given one step earlier when
   ``inverter.delay_periods == 1``, the given ones when 0) and the phase currents at the start
   of the period into a stationary-frame voltage (v_alpha, v_beta), held over the period.
2. The machine (i_d, i_q, w_m, theta_m) is integrated over T_s by classic RK4 with
   ``timing.n_substeps`` substeps. The held voltage is turned into the rotor frame at every
   RK4 stage by the stage's angle: the cached cos/sin of theta_e at the period start, then a
   rotation by the small in-period angle δ (Taylor series to δ⁹: error < 1e-14 for
   |δ| <= 0.1 rad, < 1e-11 at 0.5 rad). The cache is turned by the period's angle each step
   and recomputed with cos/sin every EXACT_EVERY samples.
   Validated against scipy solve_ivp in tests/test_plant.py.
3. The sensors sample the new state (see sim/sensors.py: the phase currents and the DC link);
   the noise of motor k at the plant's j-th sample is noise.normals4(seed, k, j) (sim/noise.py), so it depends on (seed, k, j)
   only. Reset draws a sample, each step the next one (``samples`` counts them).

Measurement arrays are views into buffers the next ``step``/``reset`` overwrites: copy what
you keep. All quantities SI: A, V, rad/s, rad, N·m, s.

Speed: the motor loops are branch-free, index motors with unsigned integers and keep
per-phase quantities in (3, n) rows, so the compiler vectorizes them (AVX2). Products and sums
are not contracted to FMA (no ``fastmath``): every operation rounds once as written, so the
code numba generates for any CPU (FMA or not, AVX2 or AVX-512 or none, ``NUMBA_CPU_NAME``)
gives the same numbers bit for bit (tests/test_reproducible.py). ``step_range`` (a tile of
motors, one period) is also the plant half of the fused closed loop (sim/fused.py). Numbers:
``pirlhfi bench sim``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from pirlhfi.sim import inverter, machine, noise, sensors
from pirlhfi.sim.errors import ParameterError
from pirlhfi.sim.params import SimPars

# Rows of the per-motor float state array st (NROWS, n).
I_D, I_Q, W_M, TH_M, COS_E, SIN_E, Y_AL, Y_BE, V_AL, V_BE, T_E, W_MEAS = range(12)
R_S, L_D, L_Q, SIG_I = range(12, 16)
V_D0, V_Q0, TH_REL = range(16, 19)  # scratch of one step: held voltage (rotor frame), turn
V_DC_K = 19  # the motor's DC-link voltage (V): inverter.V_dc or its per-motor override
NROWS = 20
# Entries of the scalar parameter vector p.
DT_RATIO, I_DEAD, PSI_F, N_P, J_M, B_M, A_QQ, A_QD, H, A_IIR, SIG_W = range(11)
LSB, ADC_MID, ADC_TOP, D_IT = range(11, 15)  # D_IT: d-saturation current i_t (0: off)
VDC_LSB, SIG_VDC = range(15, 17)  # the DC-link ADC's LSB (V) and noise std (V)
NPARS = 17  # the DC-link voltage is per motor: state row V_DC_K

TWO_PI = 2.0 * math.pi
SQRT3_2 = 0.5 * math.sqrt(3.0)
EXACT_EVERY = 256  # samples between exact recomputations of the cached cos/sin of theta_e
TILE = 64  # motors stepped together: their state (19 rows) stays in the L1 cache


@dataclass
class Measurement:
    """What the controller sees at one sample instant (views, overwritten by the next step).

    adc: (n, 3) int32 phase-current codes (a, b, c), mid-scale 2^(bits−1) = 0 A.
    w_m_meas: (n,) float64 measured mechanical speed in rad/s.
    adc_vdc: (n,) int32 DC-link voltage codes (sensors.vdc_lsb V each).
    """

    adc: np.ndarray
    w_m_meas: np.ndarray
    adc_vdc: np.ndarray


_jit = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
# the kernels that step motors, without fastmath (no FMA contraction: the same numbers on any
# CPU, see the module docstring); compiled once each (not inlined) and called by Plant and by
# sim/fused.py
_kernel = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _turn(x, y, delta):
    """(x, y) turned by −delta (rad): (x cos δ + y sin δ, y cos δ − x sin δ), sin/cos by their
    Taylor series to δ⁹/δ⁸ (error < 1e-14 for |δ| <= 0.1 rad, < 1e-11 at 0.5 rad), branch-free
    so the motor loop vectorizes."""
    d2 = delta * delta
    sn = delta * (
        1.0 - d2 * (1 / 6) * (1.0 - d2 * (1 / 20) * (1.0 - d2 * (1 / 42) * (1.0 - d2 * (1 / 72))))
    )
    cs = 1.0 - d2 * 0.5 * (1.0 - d2 * (1 / 12) * (1.0 - d2 * (1 / 30) * (1.0 - d2 * (1 / 56))))
    return x * cs + y * sn, y * cs - x * sn


@_jit
def _deriv(st, p, k, i_d, i_q, w_m, v_d, v_q, T_L, saturated):
    if saturated:
        return machine.deriv_sat(
            i_d, i_q, w_m, v_d, v_q, T_L, st[R_S, k], st[L_D, k], st[L_Q, k],
            p[PSI_F], p[N_P], p[J_M], p[B_M], p[A_QQ], p[A_QD], p[D_IT],
        )  # fmt: skip
    return machine.deriv_linear(
        i_d, i_q, w_m, v_d, v_q, T_L, st[R_S, k], st[L_D, k], st[L_Q, k],
        p[PSI_F], p[N_P], p[J_M], p[B_M],
    )  # fmt: skip


@_jit
def _torque(st, p, k, saturated):
    if saturated:
        return machine.torque_sat(
            st[I_D, k], st[I_Q, k], p[PSI_F], st[L_D, k], st[L_Q, k], p[N_P], p[A_QQ], p[A_QD],
            p[D_IT],
        )  # fmt: skip
    return machine.torque_linear(st[I_D, k], st[I_Q, k], p[PSI_F], st[L_D, k], st[L_Q, k], p[N_P])


@_kernel
def _noise_range(key0, key1, j, z, k0, k1):
    """z[:, k] = the four standard normals (alpha, beta, speed, DC link) of motor k at sample j
    (sim/noise.py), for k0 <= k < k1."""
    for k in range(k0, k1):
        z0, z1, z2, z3 = noise.normals4(key0, key1, k, j)
        z[0, k] = z0
        z[1, k] = z1
        z[2, k] = z2
        z[3, k] = z3


@_jit
def _sense(st, p, k, z, codes):
    """Sample motor k: true αβ current + noise z[:, k] -> IIR -> phase currents -> ADC codes
    codes[0:3, k]; its V_dc + noise -> the DC-link code codes[3, k]."""
    c, s = st[COS_E, k], st[SIN_E, k]
    i_al = st[I_D, k] * c - st[I_Q, k] * s
    i_be = st[I_D, k] * s + st[I_Q, k] * c
    sig = st[SIG_I, k]
    a = p[A_IIR]
    y_al = st[Y_AL, k] + a * (i_al + sig * z[0, k] - st[Y_AL, k])
    y_be = st[Y_BE, k] + a * (i_be + sig * z[1, k] - st[Y_BE, k])
    st[Y_AL, k] = y_al
    st[Y_BE, k] = y_be
    lsb, mid, top = p[LSB], p[ADC_MID], p[ADC_TOP]
    codes[0, k] = np.int32(sensors.adc_code(y_al, lsb, mid, top))
    codes[1, k] = np.int32(sensors.adc_code(-0.5 * y_al + SQRT3_2 * y_be, lsb, mid, top))
    codes[2, k] = np.int32(sensors.adc_code(-0.5 * y_al - SQRT3_2 * y_be, lsb, mid, top))
    st[W_MEAS, k] = st[W_M, k] + p[SIG_W] * z[2, k]
    v_dc = st[V_DC_K, k] + p[SIG_VDC] * z[3, k]
    codes[3, k] = np.int32(sensors.adc_code(v_dc, p[VDC_LSB], 0.0, top))


@_kernel
def _sample_all(st, p, key0, key1, j, z, codes, adc, vdc, saturated, mask):
    """Angle cache, torque and a sensor sample (sample j) of every motor where mask is set
    (reset); adc (n, 3) and vdc (n,) receive all codes."""
    n = np.uint64(st.shape[1])
    _noise_range(key0, key1, j, z, np.uint64(0), n)
    for k in range(n):
        if mask[k]:
            th_e = p[N_P] * st[TH_M, k]
            st[COS_E, k] = math.cos(th_e)
            st[SIN_E, k] = math.sin(th_e)
            st[T_E, k] = _torque(st, p, k, saturated)
            _sense(st, p, k, z, codes)
    adc_range(codes, adc, vdc, np.uint64(0), n)


@_jit
def _inverter_range(st, pending, duty, p, delay, k0, k1):
    """Held stationary-frame voltage of the motors k0 <= k < k1 for this period (delay, clamp,
    dead time from the phase currents at the start of the period); also its rotor-frame
    value. duty, pending: (3, n)."""
    dtr, idd = p[DT_RATIO], p[I_DEAD]
    for k in range(k0, k1):
        if delay:
            d_a, d_b, d_c = pending[0, k], pending[1, k], pending[2, k]
            pending[0, k], pending[1, k], pending[2, k] = duty[0, k], duty[1, k], duty[2, k]
        else:
            d_a, d_b, d_c = duty[0, k], duty[1, k], duty[2, k]
        c, s = st[COS_E, k], st[SIN_E, k]
        i_a = st[I_D, k] * c - st[I_Q, k] * s
        i_be = st[I_D, k] * s + st[I_Q, k] * c
        i_b = -0.5 * i_a + SQRT3_2 * i_be
        i_c = -0.5 * i_a - SQRT3_2 * i_be
        v_al, v_be = inverter.duties_to_alphabeta(
            inverter.dead_time_duty(d_a, i_a, dtr, idd),
            inverter.dead_time_duty(d_b, i_b, dtr, idd),
            inverter.dead_time_duty(d_c, i_c, dtr, idd),
            st[V_DC_K, k],
        )
        st[V_AL, k] = v_al
        st[V_BE, k] = v_be
        st[V_D0, k] = v_al * c + v_be * s
        st[V_Q0, k] = v_be * c - v_al * s
        st[TH_REL, k] = 0.0


@_jit
def _rk4_motor(st, p, T_L, r, k, saturated):
    """One classic RK4 substep of (i_d, i_q, w_m, theta_m − theta_m at the period start) of
    motor k under the load T_L[r, k]; each stage's rotor-frame voltage is the held one turned
    by the stage angle."""
    h = p[H]
    h2, h6 = 0.5 * h, h * (1 / 6)
    n_p = p[N_P]
    i_d, i_q, w_m, th = st[I_D, k], st[I_Q, k], st[W_M, k], st[TH_REL, k]
    vd0, vq0, tl = st[V_D0, k], st[V_Q0, k], T_L[r, k]
    vd, vq = _turn(vd0, vq0, n_p * th)
    a1, b1, c1, _t = _deriv(st, p, k, i_d, i_q, w_m, vd, vq, tl, saturated)
    e1 = w_m
    e2 = w_m + h2 * c1
    vd, vq = _turn(vd0, vq0, n_p * (th + h2 * e1))
    a2, b2, c2, _t = _deriv(st, p, k, i_d + h2 * a1, i_q + h2 * b1, e2, vd, vq, tl, saturated)
    e3 = w_m + h2 * c2
    vd, vq = _turn(vd0, vq0, n_p * (th + h2 * e2))
    a3, b3, c3, _t = _deriv(st, p, k, i_d + h2 * a2, i_q + h2 * b2, e3, vd, vq, tl, saturated)
    e4 = w_m + h * c3
    vd, vq = _turn(vd0, vq0, n_p * (th + h * e3))
    a4, b4, c4, _t = _deriv(st, p, k, i_d + h * a3, i_q + h * b3, e4, vd, vq, tl, saturated)
    st[I_D, k] = i_d + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    st[I_Q, k] = i_q + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    st[W_M, k] = w_m + h6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    st[TH_REL, k] = th + h6 * (e1 + 2.0 * e2 + 2.0 * e3 + e4)


@_jit
def _rk4_range(st, p, T_L, r, n_sub, saturated, k0, k1):
    """n_sub RK4 substeps (_rk4_motor) of the motors k0 <= k < k1. The flux model is chosen
    outside the motor loop, with a constant flag inside, so the linear machine's loop
    vectorizes (a flag tested per motor keeps the saturated flux map's code in the loop body,
    and that made the loop scalar: 4x slower)."""
    for _ in range(n_sub):
        if saturated:
            for k in range(k0, k1):
                _rk4_motor(st, p, T_L, r, k, True)
        else:
            for k in range(k0, k1):
                _rk4_motor(st, p, T_L, r, k, False)


@_jit
def _angle_range(st, p, exact, k0, k1):
    """theta_m += the period's turn (wrapped to [0, 2π)) of the motors k0 <= k < k1; the cached
    cos/sin of theta_e turned by the same angle, or recomputed exactly when ``exact`` (every
    EXACT_EVERY samples, so rounding never accumulates)."""
    n_p = p[N_P]
    for k in range(k0, k1):
        th = st[TH_M, k] + st[TH_REL, k]
        st[TH_M, k] = th - TWO_PI * math.floor(th * (1 / TWO_PI))
        c, s = _turn(st[COS_E, k], st[SIN_E, k], -n_p * st[TH_REL, k])
        st[COS_E, k] = c
        st[SIN_E, k] = s
    if exact:
        for k in range(k0, k1):
            st[COS_E, k] = math.cos(n_p * st[TH_M, k])
            st[SIN_E, k] = math.sin(n_p * st[TH_M, k])


@_jit
def adc_range(codes, adc, vdc, k0, k1):
    """adc[k, :] = codes[0:3, k] and vdc[k] = codes[3, k] for k0 <= k < k1 (the kernels keep
    (4, n) rows, which vectorize; the measurement is (n, 3) and (n,))."""
    for k in range(k0, k1):
        adc[k, 0] = codes[0, k]
        adc[k, 1] = codes[1, k]
        adc[k, 2] = codes[2, k]
        vdc[k] = codes[3, k]


@_kernel
def step_range(
    st, pending, duty, T_L, r, p, key0, key1, j, z, codes, n_sub, delay, saturated, k0, k1
):
    """Advance the motors k0 <= k < k1 (uint64: unsigned indices let the loops vectorize) by
    one T_s under the loads T_L[r, k] with the duties duty[:, k] ((3, n)), and sample them:
    sample j of the noise streams (z: (4, n) scratch of the normals), ADC codes into codes
    (4, n: the phase currents, the DC link). The kernel of Plant.step, and of the fused closed loop (sim/fused.py) tile by
    tile."""
    _inverter_range(st, pending, duty, p, delay, k0, k1)
    _rk4_range(st, p, T_L, r, n_sub, saturated, k0, k1)
    _angle_range(st, p, j % np.uint64(EXACT_EVERY) == np.uint64(0), k0, k1)
    _noise_range(key0, key1, j, z, k0, k1)
    for k in range(k0, k1):
        st[T_E, k] = _torque(st, p, k, saturated)
        _sense(st, p, k, z, codes)


@_kernel
def _step_all(
    st, pending, duty_in, duty, T_L, p, key0, key1, j, z, codes, adc, vdc, n_sub, delay, sat
):
    """Advance every motor by one T_s and sample it, TILE motors at a time (their state stays
    in the L1 cache over the RK4 substeps); returns the number of motors with a non-finite
    duty or load (then nothing is changed). duty_in (n, 3) is copied into duty (3, n); T_L is
    (1, n)."""
    n = st.shape[1]
    bad = 0
    for k in range(n):
        x = duty_in[k, 0] + duty_in[k, 1] + duty_in[k, 2] + T_L[0, k]
        bad += 0 if math.isfinite(x) else 1
        for i in range(3):
            duty[i, k] = duty_in[k, i]
    if bad:
        return bad
    for k0 in range(0, n, TILE):
        a, b = np.uint64(k0), np.uint64(min(n, k0 + TILE))
        step_range(st, pending, duty, T_L, 0, p, key0, key1, j, z, codes, n_sub, delay, sat, a, b)
        adc_range(codes, adc, vdc, a, b)
    return 0


def _per_motor(name: str, value, default: float, n: int, sign: str | None) -> np.ndarray:
    """A per-motor (n,) float array from None (default), a scalar or an array, checked finite
    and, with sign "positive"/"nonneg", > 0 or >= 0."""
    arr = np.full(n, default) if value is None else np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(f"per-motor {name}: expected shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"per-motor {name}: must be finite")
    if sign == "positive" and not np.all(arr > 0):
        raise ParameterError(f"per-motor {name}: must be > 0, got min {arr.min()}")
    if sign == "nonneg" and not np.all(arr >= 0):
        raise ParameterError(f"per-motor {name}: must be >= 0, got min {arr.min()}")
    return arr


class Plant:
    """N independent motors with inverter and sensors; see the module docstring.

    ``Plant(pars, n, seed, R_s=..., L_d=..., L_q=..., sigma_i=..., V_dc=...)``: the optional
    per-motor values (scalars or (n,) arrays, SI units) override the ones in ``pars`` motor by
    motor, e.g. R_s +15 % on some motors, or a sagging DC link (V_dc below inverter.V_dc: the
    controller, tuned for the nominal one, does not know). Motor k's sensor noise depends on
    (seed, k) and the sample count only, never on n.
    """

    def __init__(
        self,
        pars: SimPars,
        n: int,
        seed: int,
        *,
        R_s=None,
        L_d=None,
        L_q=None,
        sigma_i=None,
        V_dc=None,
    ) -> None:
        if not isinstance(n, int | np.integer) or n < 1:
            raise ParameterError(f"plant: number of motors n must be an integer >= 1, got {n!r}")
        if not isinstance(seed, int | np.integer) or not 0 <= seed < 2**64:
            raise ParameterError(f"plant: seed must be an integer in [0, 2^64), got {seed!r}")
        self.pars = pars
        self.n = int(n)
        self.seed = int(seed)
        m, inv, sen, tim = pars.motor, pars.inverter, pars.sensors, pars.timing
        self._st = np.zeros((NROWS, self.n))
        self._st[R_S] = _per_motor("R_s", R_s, m.R_s, self.n, "positive")
        self._st[L_D] = _per_motor("L_d", L_d, m.L_d, self.n, "positive")
        self._st[L_Q] = _per_motor("L_q", L_q, m.L_q, self.n, "positive")
        self._st[SIG_I] = _per_motor("sigma_i", sigma_i, sen.sigma_i, self.n, "nonneg")
        self._st[V_DC_K] = _per_motor("V_dc", V_dc, inv.V_dc, self.n, "positive")
        if np.any(self._st[L_D] == self._st[L_Q]):
            raise ParameterError("per-motor L_d/L_q: L_d == L_q on some motor (no saliency)")
        a_qq, a_qd = (0.0, 0.0) if m.saturation is None else (m.saturation.a_qq, m.saturation.a_qd)
        p = np.zeros(NPARS)
        p[DT_RATIO], p[I_DEAD] = inv.t_dead / tim.T_s, inv.i_dead
        p[PSI_F], p[N_P], p[J_M], p[B_M] = m.psi_f, m.n_p, m.J, m.B
        p[A_QQ], p[A_QD] = a_qq, a_qd
        p[H] = tim.T_s / tim.n_substeps
        p[A_IIR], p[SIG_W] = sensors.iir_coeff(pars), sen.sigma_w
        p[LSB], p[ADC_MID] = sensors.adc_lsb(pars), float(1 << (sen.adc_bits - 1))
        p[ADC_TOP] = float((1 << sen.adc_bits) - 1)
        p[D_IT] = machine.d_sat_current(pars)
        p[VDC_LSB], p[SIG_VDC] = sensors.vdc_lsb(pars), sen.sigma_vdc
        self._p = p
        self._n_sub = tim.n_substeps
        self._delay = inv.delay_periods
        self._saturated = m.saturation is not None or m.d_saturation is not None
        self._pending = np.full((3, self.n), 0.5)  # duties in flight (3, n)
        self._duty = np.zeros((3, self.n))  # the duties of this step (3, n)
        self._codes = np.zeros((4, self.n), dtype=np.int32)  # ADC codes (4, n), DC link last
        self._adc = np.zeros((self.n, 3), dtype=np.int32)
        self._vdc = np.zeros(self.n, dtype=np.int32)
        self._T_L = np.zeros(self.n)
        self._z = np.zeros((4, self.n))  # the normals of the latest sample (scratch)
        self._j = 0  # samples drawn from the noise streams since the seed was set
        self._meas = Measurement(adc=self._adc, w_m_meas=self._st[W_MEAS], adc_vdc=self._vdc)
        self._k = 0
        self.reset()

    @property
    def t(self) -> float:
        """Time in s since the last reset (ticks × T_s)."""
        return self._k * self.pars.timing.T_s

    # True state, rotor frame (views, SI units).
    @property
    def i_d(self) -> np.ndarray:
        """True d current (n,) in A."""
        return self._st[I_D]

    @property
    def i_q(self) -> np.ndarray:
        """True q current (n,) in A."""
        return self._st[I_Q]

    @property
    def w_m(self) -> np.ndarray:
        """True mechanical speed (n,) in rad/s."""
        return self._st[W_M]

    @property
    def theta_m(self) -> np.ndarray:
        """True mechanical angle (n,) in rad, wrapped to [0, 2π)."""
        return self._st[TH_M]

    @property
    def theta_e(self) -> np.ndarray:
        """True electrical angle n_p theta_m (n,) in rad, wrapped to [0, 2π) (a new array)."""
        return np.mod(self.pars.motor.n_p * self._st[TH_M], 2.0 * np.pi)

    @property
    def T_e(self) -> np.ndarray:
        """True electromagnetic torque (n,) in N·m at the current state."""
        return self._st[T_E]

    @property
    def v_alpha(self) -> np.ndarray:
        """Stationary-frame voltage (n,) in V applied over the last period (after dead time)."""
        return self._st[V_AL]

    @property
    def v_beta(self) -> np.ndarray:
        """Stationary-frame voltage (n,) in V applied over the last period (after dead time)."""
        return self._st[V_BE]

    @property
    def R_s(self) -> np.ndarray:
        """Per-motor stator resistance (n,) in Ω."""
        return self._st[R_S]

    @property
    def L_d(self) -> np.ndarray:
        """Per-motor unsaturated d inductance (n,) in H."""
        return self._st[L_D]

    @property
    def L_q(self) -> np.ndarray:
        """Per-motor unsaturated q inductance (n,) in H."""
        return self._st[L_Q]

    @property
    def measurement(self) -> Measurement:
        """The latest measurement (what reset/step returned: views into the sample buffers)."""
        return self._meas

    @property
    def state(self) -> dict[str, np.ndarray]:
        """The true state as views: i_d, i_q (A), w_m (rad/s), theta_m (rad)."""
        return {"i_d": self.i_d, "i_q": self.i_q, "w_m": self.w_m, "theta_m": self.theta_m}

    def set_motor_pars(self, idx, *, R_s=None, L_d=None, L_q=None, sigma_i=None) -> None:
        """Change per-motor R_s (Ω), L_d, L_q (H), sigma_i (A) of the motors ``idx`` (an index
        array or mask; values scalars or one per selected motor), e.g. to re-randomize motors
        at an episode start. Checked like the constructor's arrays."""
        sel = np.arange(self.n)[idx]
        new = self._st[R_S : SIG_I + 1].copy()
        for row, name, v, sign in (
            (R_S, "R_s", R_s, "positive"),
            (L_D, "L_d", L_d, "positive"),
            (L_Q, "L_q", L_q, "positive"),
            (SIG_I, "sigma_i", sigma_i, "nonneg"),
        ):
            if v is not None:
                new[row - R_S, sel] = _per_motor(name, v, 0.0, sel.size, sign)
        if np.any(new[L_D - R_S] == new[L_Q - R_S]):
            raise ParameterError("per-motor L_d/L_q: L_d == L_q on some motor (no saliency)")
        self._st[R_S : SIG_I + 1] = new

    def kernel_args(self) -> tuple:
        """The plant's arrays and settings in the order of sim/fused.py's kernel: st, pending,
        duty, codes, z, adc, vdc, p, key (2 words), sample count, n_sub, delay, saturated."""
        k0, k1 = self.noise_key
        return (
            self._st, self._pending, self._duty, self._codes, self._z, self._adc, self._vdc,
            self._p,
            k0, k1, np.uint64(self._j), self._n_sub, self._delay, self._saturated,
        )  # fmt: skip

    def advanced(self, n_ticks: int) -> None:
        """Count n_ticks steps (and samples) that a kernel ran on kernel_args."""
        self._k += int(n_ticks)
        self._j += int(n_ticks)

    @property
    def noise_key(self) -> tuple[np.uint64, np.uint64]:
        """The Philox key (low, high word) of the noise streams (sim/noise.py)."""
        k0, k1 = noise.key(self.seed)
        return np.uint64(k0), np.uint64(k1)

    @property
    def samples(self) -> int:
        """Samples drawn from the noise streams since the seed was set (the next one's index)."""
        return self._j

    def get_state(self) -> dict:
        """Everything needed to continue exactly (arrays copied; the noise streams are the seed
        and the sample count); restore with set_state."""
        return {
            "st": self._st.copy(),
            "pending": self._pending.copy(),
            "codes": self._codes.copy(),
            "adc": self._adc.copy(),
            "vdc": self._vdc.copy(),
            "k": self._k,
            "seed": self.seed,
            "samples": self._j,
        }

    def set_state(self, state: dict) -> None:
        """Restore what get_state returned (from a plant of the same n and pars)."""
        try:
            mine = {"st": self._st, "pending": self._pending, "codes": self._codes}
            mine["adc"] = self._adc
            mine["vdc"] = self._vdc
            arrays = {k: np.asarray(state[k]) for k in mine}
            for key in mine:
                if arrays[key].shape != mine[key].shape:
                    raise ParameterError(
                        f"plant.set_state: {key} has shape {arrays[key].shape}, expected "
                        f"{mine[key].shape}"
                    )
            seed, samples = int(state["seed"]), int(state["samples"])
            if not (0 <= seed < 2**64 and samples >= 0):
                raise ParameterError(f"plant.set_state: bad seed {seed} or samples {samples}")
            for key, a in mine.items():
                a[:] = arrays[key]
            self._k = int(state["k"])
            self.seed, self._j = seed, samples
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, ParameterError):
                raise
            raise ParameterError(f"plant.set_state: bad state ({e!r})") from e

    def reset(
        self, i_d=0.0, i_q=0.0, w_m=0.0, theta_m=0.0, seed: int | None = None, mask=None
    ) -> Measurement:
        """Set the state (scalars or (n,) arrays, SI units) and t = 0; the sensor filter starts
        settled on the true current, the pending duty is 0.5 on every phase (zero voltage).
        ``seed`` restarts the noise streams from a new seed; otherwise they continue.
        Returns the measurement at t = 0.

        mask (bool (n,)): reset only these motors (values outside the mask are ignored); the
        others keep their state, in-flight duty, last sample and noise stream, and t runs on.
        The reset motors' first sample reuses their own stream's latest draw (the shared
        sample count does not move), so no motor's noise sequence is shifted. seed must be
        None with a mask (restarting streams is all motors or none)."""
        if mask is None:
            sel = np.ones(self.n, dtype=bool)
        else:
            sel = np.asarray(mask, dtype=bool)
            if sel.shape != (self.n,):
                raise ParameterError(f"plant.reset: mask must have shape ({self.n},)")
            if seed is not None:
                raise ParameterError("plant.reset: seed restarts every stream; not with a mask")
        if seed is not None and not (isinstance(seed, int | np.integer) and 0 <= seed < 2**64):
            raise ParameterError(f"plant.reset: seed must be an integer in [0, 2^64), got {seed!r}")
        for row, name, v in ((I_D, "i_d", i_d), (I_Q, "i_q", i_q), (W_M, "w_m", w_m)):
            self._st[row, sel] = _per_motor(name, v, 0.0, self.n, sign=None)[sel]
        th_m = np.mod(_per_motor("theta_m", theta_m, 0.0, self.n, sign=None), 2 * np.pi)
        self._st[TH_M, sel] = th_m[sel]
        if seed is not None:
            self.seed, self._j = int(seed), 0
        th_e = self.pars.motor.n_p * self._st[TH_M, sel]
        i_d0, i_q0 = self._st[I_D, sel], self._st[I_Q, sel]
        self._st[Y_AL, sel] = i_d0 * np.cos(th_e) - i_q0 * np.sin(th_e)
        self._st[Y_BE, sel] = i_d0 * np.sin(th_e) + i_q0 * np.cos(th_e)
        self._st[V_AL, sel] = 0.0
        self._st[V_BE, sel] = 0.0
        self._pending[:, sel] = 0.5
        if mask is None:
            self._k = 0
            j = self._j
            self._j += 1
        else:
            j = max(self._j - 1, 0)
        k0, k1 = self.noise_key
        _sample_all(
            self._st,
            self._p,
            k0,
            k1,
            np.uint64(j),
            self._z,
            self._codes,
            self._adc,
            self._vdc,
            self._saturated,
            sel,
        )
        return self._meas

    def step(self, duty_abc: np.ndarray, T_L) -> Measurement:
        """Apply the (delayed) duties over one T_s with load torque T_L (scalar or (n,) N·m);
        returns the measurement sampled at the new time. duty_abc: float64 (n, 3), clamped to
        [0, 1]. Raises ParameterError on a wrong shape or a non-finite value."""
        duty = np.ascontiguousarray(duty_abc, dtype=np.float64)
        if duty.shape != (self.n, 3):
            raise ParameterError(
                f"plant.step: duty_abc must have shape ({self.n}, 3), got {duty.shape}"
            )
        if np.ndim(T_L) == 0:
            self._T_L[:] = T_L
            load = self._T_L
        else:
            load = np.ascontiguousarray(T_L, dtype=np.float64)
            if load.shape != (self.n,):
                raise ParameterError(
                    f"plant.step: T_L must be a scalar or shape ({self.n},), got {load.shape}"
                )
        k0, k1 = self.noise_key
        bad = _step_all(
            self._st, self._pending, duty, self._duty, load.reshape(1, self.n), self._p, k0, k1,
            np.uint64(self._j), self._z, self._codes, self._adc, self._vdc, self._n_sub, self._delay,
            self._saturated,
        )  # fmt: skip
        if bad:
            raise ParameterError(f"plant.step: non-finite duty or T_L on {bad} motor(s)")
        self._j += 1
        self._k += 1
        return self._meas
