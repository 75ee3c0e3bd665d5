"""The golden controller: one 100 µs tick of sensorless FOC with HFI; C twin ``fw_ctrl.c``.

Per tick (``step``): ADC codes -> currents (Q10 A) -> Clarke -> Park at theta_hat -> band-pass
at f_h (bpf) splits each axis into its carrier part and the rest (x - bpf(x), a notch: the
current PI never sees the carrier, so it does not cancel the injection) -> the demodulator's
input is the tick-to-tick difference of i_q through a narrower band-pass (bpf_h): the
difference suppresses the slow load current 17x more than the carrier (2 sin(pi f T_s)), so
current-loop transients do not read as angle error -> torque estimate from the notched
currents -> every n_slow-th tick the slow task (below) -> demodulate the HF
q current (demod) -> current PIs with decoupling from w_hat -> add V_h sin(carrier) to v_d ->
inverse Park at theta_hat + k_adv w_hat (delay compensation) -> SVPWM duties -> observer
update to the next tick's theta_hat, w_hat, T_L_hat.

Slow task (first tick of every block of n_slow ticks, i.e. every 1 ms): the observation
obs[6] = block means of [i_d, i_q, w_hat, T_e_hat] and the current T_L_hat and V_h, from the
block that just ended (``form_obs``); speed PI on the block-mean w_hat -> i_q* (+ T_L_hat / K_t
feed-forward, low-passed: tl_feedforward), i_d* = 0; amplitude law V_h = clip(V_h + dV_h) with
dV_h from the policy (an external action is read from the input of this tick) and the 1/V_h
update of the demodulator in use (the other one's gain keeps its init value).

Embedded actor (policy ACTOR): the slow task runs ``mlp.step(actor, obs_vec, mlp_scratch,
actor_out)`` on the observation it just formed (the model's n_in = 5 or 6 first entries; the
obs="paper" or "paper+vh" actor) and takes its command vh_law.actor_cmd(actor_out[0]) (a dV_h, a
target or a correction to the schedule's target, per cfg.vh.cmd_mode: vh_law.command_dvh, fed
the block means of i_q and w_hat). The model is
an argument of init/step (C ``const fw_mlp_model_t *actor``, NULL when the policy is not ACTOR:
here mlp.EMPTY); its activation buffers live in the state (``mlp_scratch``, MLP_MAX_WIDTH).
init checks the pairing: policy ACTOR needs a model that passes mlp.validate with the state's
scratch (2 MLP_MAX_WIDTH words: no layer wider than MLP_MAX_WIDTH) and has n_in 5 or 6 and
n_out 1 (else status.ERR_ACTOR); other policies ignore the model.

Injection (``injection``): SINE, the paper's carrier V_h sin(phase) on d with the notch and
demodulator above; or SQUARE, ±V_h on alternate ticks with sqdemod.py's demodulator and the
two-tap mean of the currents as PI feedback (no band-passes).

Modes (``mode``, a small state machine in the state): DETECT (the start-up pulses of
``startup``: the rotor angle with its polarity, open-loop voltage, the observer held) -> HFI
(the carrier steers the observer) -> BLEND -> EMF (the handover weight ``blend`` of
``handover``, from |w_hat| with hysteresis, mixes the back-EMF observer's angle error into
the observer's, e = (1 − blend) e_HFI + blend e_EMF, and scales the carrier by (1 − blend)) and
back the same way. ``startup_on`` 0 starts in HFI at theta_hat = 0 (then the rotor must be within
±90° e of it, or the HF signal locks at theta + pi). The EMF observer (``emf``) runs every tick
when the handover or the lock-loss detector is enabled (``emf_used``); while blend is 0 it is
pinned to theta_hat. With both off (the paper's setup) nothing reads it (blend stays 0, the
detector never acts), so it does not run: s.emf and s.e_emf hold their init values (the recorded
theta_emf is 0) and every other state field and the duties are what they would be with it running.
The block sums acc_e, acc_vq only feed the detector and stay 0 while it is off. The slow task runs
the lock-loss detector (``lockloss``, when enabled): FLIP (theta_hat += pi), REACQUIRE (DETECT
again) or RESEED (theta_hat, w_hat from the EMF observer), each a re-alignment of the estimate that
resets the current and speed integrators, the filters and the load estimate and keeps everything
else (``_realign``), ROLLBACK (HFI lost track and a trusted state is held: the re-alignment to
snap_ok, the observer's angle, speed, load estimate, the speed integrator and the handover weight
at the start of the last block that passed every check, the angle carried forward at that speed;
``_snapshot`` keeps it, ``_rollback``), or PIN (the EMF observer restarts from theta_hat, w_hat: in
the blend its angle contradicted the HF axis; the estimate is kept); ``lock.events`` counts them.
Each re-alignment drops the snapshots (they hold the old frame).

DC-link measurement (cfg vdc_on 1, CtrlPars.vdc_sensor): the input adc_vdc (the link's ADC
code) times vdc_gain is low-passed every tick (``vdc_sample``: vdc_lp, a first-order IIR of gain
2^-vdc_shift, time constant about 2^vdc_shift ticks: 0.8 ms at shift 3; the first sample
after init sets it); the slow task turns it
into V_meas, the factor k_vdc = V_nom / V_meas (Q16, V_nom the modulator's cfg svpwm.v_dc)
and, by r_vdc = V_meas / V_nom, the link's voltage limit v_lim_link and the EMF observer's
dead-time voltage v_dt_link (two integer divisions and two products per slow task:
``vdc_update``). Per tick the commanded alpha, beta voltage is scaled by k_vdc just before the
modulator (its duties assume V_nom: the scaled command applies the commanded volts on the real
link), the current loop is limited by v_lim_link (the real limit; the carrier's room is taken
from it) and the EMF observer takes v_dt_link; the EMF observer keeps being fed the commanded
voltage, which now is what the link applies. V_meas below vdc_min (a broken sensor, a collapsed
link) trips VDC_LOW when the supervisor is on (in any mode; fault.latch); V_meas is clamped to
[vdc_min, vdc_max] either way. vdc_on 0: k_vdc = 2^16, v_lim_link = v_lim and v_dt_link = emf.v_dt
for ever, every output bit-identical to a controller without the measurement.

Fault reaction (``fault``, when enabled): the slow task outside DETECT runs the supervisor
(fault.py: OVERSPEED, LOCK_UNRECOVERED, DISAGREE, WRONG_WAY; VDC_LOW: vdc_update, in any
mode); a trip latches mode FAULT, the
safe state: the zero voltage vector (all duties 50 %) every tick, no current control, no
carrier, the observers stopped; out.fault carries the code (0 while none). In FAULT the slow
task only counts the slow tasks at rest (fault.rest, from the measured |i|); ``restart``
re-initializes the controller once fault.restart_ok (see fault.py for the choice of the safe
state). Disabled, the supervisor never runs and out.fault stays 0: every other output as without it.
"""

from __future__ import annotations

import numba
import numpy as np

from pirlhfi.sim.fw_ref import (
    bpf,
    carrier,
    demod,
    emf,
    fault,
    handover,
    lockloss,
    mlp,
    observer,
    pi,
    sqdemod,
    startup,
    status,
    svpwm,
    transforms,
    vh_law,
)
from pirlhfi.sim.fw_ref.qmath import (
    angle_diff,
    clamp,
    isqrt,
    mul_div_trunc,
    rshift_round,
    sat16,
    sat32,
    sin_q15,
    wrap_u32,
)

MLP_MAX_WIDTH = 64  # widest actor layer (input included) the state's scratch holds (even)
DETECT = 0  # mode: start-up pulses (startup.py)
HFI = 1  # mode: the HF carrier alone steers the observer (blend 0)
BLEND = 2  # mode: HFI and EMF angle errors mixed (0 < blend < ONE)
EMF = 3  # mode: the back-EMF observer alone (blend ONE, no carrier)
FAULT = 4  # mode: the latched safe state of a fault trip (zero voltage vector, fault.py)
MODE_NAMES = {DETECT: "detect", HFI: "hfi", BLEND: "blend", EMF: "emf", FAULT: "fault"}
K_RAD_Q15 = 51472  # 2 pi 2^13: rshift_round(binary angle k_rad, 30) = the angle in Q15 rad
HALF_TURN = 1 << 31
SINE = 0  # injection: V_h sin(carrier phase) on the estimated d axis (the paper's)
SQUARE = 1  # injection: ±V_h on alternate ticks (sqdemod.py)
INJECTION_NAMES = {"sine": SINE, "square": SQUARE}
K_W_EMF_MAX = 4096  # largest k_w_emf (16x, Q8): err * gain stays far inside int64
SETTLE_TICKS = 30  # ticks after a re-alignment without e_HFI (3 ms: the band-pass rings ~1 ms)
VDC_ONE = 1 << 16  # k_vdc, r_vdc of the nominal link (Q16)

snap_t = np.dtype(
    [
        ("integ", np.int64),  # speed PI integrator, Q10 A Q(w_pi.ki_shift)
        ("theta", np.uint32),  # observer angle, binary angle
        ("w", np.int32),  # observer speed, BAPT
        ("tl", np.int32),  # observer load estimate T_L_hat, Q10 N·m
        ("blend", np.int32),  # handover weight, Q15
        ("age", np.int32),  # slow tasks since it was taken; in snap_ok 0: none held
    ],
    align=True,
)  # a state the lock-loss detector's ROLLBACK restarts from (_snapshot, _rollback)

ctrl_cfg_t = np.dtype(
    [
        ("id_pi", pi.pi_cfg_t),  # d current PI: Q10 A in, Q10 V out
        ("iq_pi", pi.pi_cfg_t),  # q current PI: Q10 A in, Q10 V out
        ("w_pi", pi.pi_cfg_t),  # speed PI: BAPT in, Q10 A out (i_q*), called every n_slow ticks
        ("bpf", bpf.bpf_cfg_t),  # band-pass at f_h of the notch, shared by the d and q axes
        ("bpf_h", bpf.bpf_cfg_t),  # narrower band-pass at f_h of the demodulator input
        ("carrier", carrier.carrier_cfg_t),
        ("demod", demod.demod_cfg_t),
        ("obs", observer.observer_cfg_t),
        ("svpwm", svpwm.svpwm_cfg_t),
        ("vh", vh_law.vh_cfg_t),
        ("adc_offset", np.int32, (3,)),  # ADC code of 0 A per phase
        ("adc_gain", np.int32),  # Q10 A per ADC code, Q16
        ("n_slow", np.int32),  # ticks per slow task (10: 1 ms)
        ("k_avg", np.int32),  # 1 / n_slow, Q16
        ("v_lim", np.int32),  # |v_dq| limit incl. the carrier (V_dc/sqrt3, linear SVPWM), Q10 V
        ("k_ld", np.int32),  # L_d per BAPT of speed: w * k_ld >> 24 = w L_d in Q16 ohm
        ("k_lq", np.int32),  # L_q per BAPT, same format
        ("k_psi", np.int32),  # psi_f per BAPT: w * k_psi >> 24 = w psi_f in Q10 V
        ("k_t", np.int32),  # 1.5 n_p psi_f, Q16 N·m/A (Q10 A -> Q10 N·m)
        ("k_rel", np.int32),  # 1.5 n_p (L_d - L_q): (i_d i_q >> 10) * k_rel >> 24, Q10 N·m
        ("k_tl_iq", np.int32),  # 1 / K_t = 1 / (1.5 n_p psi_f), Q16 (Q10 N·m -> Q10 A); 0: no
        # load feed-forward (tl_feedforward)
        ("tl_ff_shift", np.int32),  # low-pass of T_L_hat per slow task: 2^-shift (0..15)
        ("k_adv", np.int32),  # angle advance in ticks of w_hat for the inverse Park, Q8 (1.5)
        ("k_obs_w", np.int32),  # BAPT -> obs Q6 rad/s, Q30
        ("iq_filt_shift", np.int32),  # per-tick low-pass of i_q* -> i_q_cmd: 2^-shift (0..15)
        ("k_vpred", np.int32),  # T_s / L_q of the model, Q16 A per V (>= 0; 0: no prediction)
        ("su", startup.startup_cfg_t),  # start-up pulses (polarity detection)
        ("emf", emf.emf_cfg_t),  # back-EMF observer
        ("ho", handover.handover_cfg_t),  # HFI/EMF handover weight
        ("lock", lockloss.lockloss_cfg_t),  # lock-loss detector
        ("startup_on", np.int32),  # 1: start (init) in DETECT; 0: in HFI at theta_hat = 0
        ("k_tl_hold", np.int32),  # 1 / K_t, Q16: T_L_hat feed-forward while hold counts down
        ("n_hold", np.int32),  # slow tasks of load feed-forward after the start-up pulses
        ("sq", sqdemod.sqdemod_cfg_t),  # square-wave demodulator
        ("injection", np.int32),  # SINE (the paper's carrier) or SQUARE (±V_h, f_s / 2)
        ("fault", fault.fault_cfg_t),  # fault supervisor
        ("k_w_emf", np.int32),  # speed-error gain at blend ONE (EMF), Q8 (256: 1; speed_error)
        ("k_w_db", np.int32),  # |speed error| below which that gain stays 1, BAPT (>= 0)
        ("vdc_on", np.int32),  # 1: the duties, v_lim and v_dt follow the measured V_dc; 0: nominal
        ("vdc_gain", np.int32),  # Q10 V per V_dc ADC code, Q16 (code * gain: Q26 V; > 0 if on)
        ("vdc_shift", np.int32),  # per-tick low-pass of V_dc: 2^-shift (1..15; 3: 0.8 ms)
        ("vdc_min", np.int32),  # V_meas below this trips VDC_LOW (supervisor on), Q10 V; V_meas
        # is clamped to [vdc_min, vdc_max]; svpwm.v_dc / 4 <= vdc_min <= svpwm.v_dc
        ("vdc_max", np.int32),  # upper clamp of V_meas, Q10 V (svpwm.v_dc..2 svpwm.v_dc)
    ],
    align=True,
)

ctrl_state_t = np.dtype(
    [
        ("id_pi", pi.pi_state_t),
        ("iq_pi", pi.pi_state_t),
        ("w_pi", pi.pi_state_t),
        ("acc_id", np.int64),  # block sum of i_d (notched), Q10 A
        ("acc_iq", np.int64),  # block sum of i_q (notched), Q10 A
        ("acc_w", np.int64),  # block sum of w_hat, BAPT
        ("acc_te", np.int64),  # block sum of T_e_hat, Q10 N·m
        ("tl_lp", np.int64),  # T_L_hat low-passed for the load feed-forward, Q26 N·m
        ("bpf_d", bpf.bpf_state_t),
        ("bpf_q", bpf.bpf_state_t),
        ("bpf_h", bpf.bpf_state_t),
        ("carrier", carrier.carrier_state_t),
        ("demod", demod.demod_state_t),
        ("obs", observer.observer_state_t),
        ("vh", vh_law.vh_state_t),
        ("i_alpha", np.int32),  # measured alpha current, Q10 A
        ("i_beta", np.int32),  # measured beta current, Q10 A
        ("i_d", np.int32),  # measured d current in the estimated frame (incl. carrier), Q10 A
        ("i_q", np.int32),  # measured q current in the estimated frame (incl. carrier), Q10 A
        ("i_d_lf", np.int32),  # i_d with the carrier notched out (PI feedback), Q10 A
        ("i_q_lf", np.int32),  # i_q with the carrier notched out (PI feedback), Q10 A
        ("i_qh", np.int32),  # band-passed q-current difference (demodulator input), Q10 A
        ("vq_drive_1", np.int32),  # v_q* - ff_q of the last tick (R i_q + L_q di_q/dt), Q10 V
        ("vq_drive_2", np.int32),  # the same, of the tick before
        ("id_ref", np.int32),  # i_d*, Q10 A
        ("iq_ref", np.int32),  # i_q* from the speed loop (every n_slow ticks), Q10 A
        ("iq_cmd", np.int32),  # i_q* low-passed per tick (PI reference), Q10 A
        ("v_d", np.int32),  # commanded v_d incl. the carrier, Q10 V (estimated frame)
        ("v_q", np.int32),  # commanded v_q, Q10 V
        ("v_alpha", np.int32),  # commanded v_alpha, Q10 V
        ("v_beta", np.int32),  # commanded v_beta, Q10 V
        ("te_hat", np.int32),  # torque estimate from the notched currents, Q10 N·m
        ("slow_count", np.int32),  # ticks until the next slow task (0: this tick)
        ("acc_n", np.int32),  # ticks summed in the acc_* fields
        ("obs_vec", np.int16, (6,)),  # actor observation, formats.Q_OBS
        ("actor_out", np.int32, (1,)),  # last actor output (policy ACTOR), actor output LSBs
        ("mlp_scratch", np.int16, (2 * MLP_MAX_WIDTH,)),  # actor activations (mlp.step scratch)
        ("su", startup.startup_state_t),
        ("emf", emf.emf_state_t),
        ("lock", lockloss.lockloss_state_t),
        ("acc_e", np.int64),  # block sum of |e_HFI|, Q15 rad (lock-loss detector on; else 0)
        ("acc_vq", np.int64),  # block sum of the commanded v_q, Q10 V (the same)
        ("mode", np.int32),  # DETECT, HFI, BLEND or EMF
        ("blend", np.int32),  # handover weight of the EMF angle, Q15 (0..handover.ONE)
        ("vh_app", np.int32),  # carrier amplitude applied, V_h (1 − blend), Q10 V
        ("e_emf", np.int32),  # theta_EMF − theta_hat, Q15 rad (saturated to ±1 rad)
        ("hold", np.int32),  # slow tasks of load feed-forward left (start-up load hold)
        ("settle", np.int32),  # ticks left in which e_HFI is not used (after a re-alignment)
        ("snap_new", snap_t),  # the state at the start of the block the detector checks next
        ("snap_ok", snap_t),  # the state at the start of the last block that passed every check
        ("sq", sqdemod.sqdemod_state_t),
        ("fault", fault.fault_state_t),
        ("vdc_lp", np.int64),  # V_dc low-passed, Q26 V (vdc_on; else V_nom 2^16)
        ("k_vdc", np.int32),  # V_nom / V_meas, Q16 (the command's scale before the modulator)
        ("v_lim_link", np.int32),  # the current loop's voltage limit on the link, Q10 V
        ("v_dt_link", np.int32),  # the EMF observer's dead-time voltage on the link, Q10 V
        ("vdc_seeded", np.int32),  # 0 after init: the next sample seeds vdc_lp; then 1
    ],
    align=True,
)

ctrl_in_t = np.dtype(
    [
        ("adc", np.int32, (3,)),  # phase-current ADC codes a, b, c
        ("w_ref", np.int32),  # electrical speed reference, BAPT
        ("vh_cmd", np.int32),  # external amplitude command (policy EXTERNAL), Q10 V: dV_h per
        # slow task, or the target minus cfg.vh.cmd_center or minus the schedule's target
        # (vh_law.command_dvh)
        ("adc_vdc", np.int32),  # DC-link voltage ADC code (0..65535; read when cfg vdc_on)
    ],
    align=True,
)

ctrl_out_t = np.dtype(
    [
        ("duty", np.uint16, (3,)),  # duties of phases a, b, c, Q15 unsigned (32768 = 1.0)
        ("fault", np.uint16),  # fault code: fault.NONE (0) or the latched trip (fault.NAMES)
    ],
    align=True,
)

# _nrt=False: compiled without numba's reference counting. These functions never allocate (a
# compile error if one did); with it, every call paid an atomic incref and decref of each of
# the actor model's 11 arrays, 60 % of the controller's time.
_jit = numba.njit(cache=True, nogil=True, _nrt=False)


@_jit
def actor_ok(actor) -> bool:
    """True if actor fits the controller (C fw_ctrl_actor_ok): it passes mlp.validate with the
    scratch the state holds (2 MLP_MAX_WIDTH int16 words, so no layer, input included, wider
    than MLP_MAX_WIDTH) and has n_in 5 or 6 (obs_vec entries) and one output."""
    if mlp.validate(actor, 2 * MLP_MAX_WIDTH) != status.OK:
        return False
    n_in = actor.sizes[0]
    return (n_in == 5 or n_in == 6) and actor.sizes[actor.sizes.shape[0] - 1] == 1


@_jit
def _first(st, nxt) -> np.int64:
    """st if it is an error already, else nxt: the first invalid part wins."""
    if st != status.OK:
        return np.int64(st)
    return np.int64(nxt)


@_jit
def init(s, c, actor) -> np.int64:
    """Reset every state field and validate cfg and the actor pairing (actor: an MlpModel, or
    mlp.EMPTY when the policy is not ACTOR); returns status.OK or the first invalid part in the
    order status.ERR_PI .. ERR_FAULT (status.NAMES)."""
    # every block init runs (each resets its state); the first code other than OK is the status
    st = pi.init(s.id_pi, c.id_pi)
    st = _first(st, pi.init(s.iq_pi, c.iq_pi))
    st = _first(st, pi.init(s.w_pi, c.w_pi))
    st = _first(st, bpf.init(s.bpf_d, c.bpf))
    st = _first(st, bpf.init(s.bpf_q, c.bpf))
    st = _first(st, bpf.init(s.bpf_h, c.bpf_h))
    st = _first(st, carrier.init(s.carrier, c.carrier))
    st = _first(st, demod.init(s.demod, c.demod))
    st = _first(st, observer.init(s.obs, c.obs))
    st = _first(st, vh_law.init(s.vh, c.vh))
    bad = c.n_slow < 1 or c.adc_gain <= 0 or c.k_avg <= 0 or c.v_lim <= 0
    bad = bad or c.iq_filt_shift < 0 or c.iq_filt_shift > 15
    bad = bad or c.k_vpred < 0
    bad = bad or c.tl_ff_shift < 0 or c.tl_ff_shift > 15
    bad = bad or c.k_w_emf < 256 or c.k_w_emf > K_W_EMF_MAX or c.k_w_db < 0
    bad = bad or c.svpwm.v_dc <= 0 or c.svpwm.k_duty <= 0
    bad = bad or c.startup_on < 0 or c.startup_on > 1 or c.k_tl_hold < 0 or c.n_hold < 0
    bad = bad or not vdc_cfg_ok(c)
    st = _first(st, status.ERR_CTRL if bad else status.OK)
    if c.vh.policy == vh_law.ACTOR and not actor_ok(actor):
        st = _first(st, status.ERR_ACTOR)
    st = _first(st, startup.init(s.su, c.su))
    st = _first(st, emf.init(s.emf, c.emf))
    st = _first(st, handover.init(c.ho))
    st = _first(st, lockloss.init(s.lock, c.lock))
    st = _first(st, fault.init(s.fault, c.fault))
    sq_st = sqdemod.init(s.sq, c.sq)
    st = _first(st, sq_st if c.injection == SQUARE else np.int64(status.OK))
    if c.injection != SINE and c.injection != SQUARE:
        st = _first(st, status.ERR_SQDEMOD)
    demod.set_vh(s.demod, c.demod, s.vh.vh)
    sqdemod.set_vh(s.sq, c.sq, s.vh.vh)
    s.acc_id = 0
    s.acc_iq = 0
    s.acc_w = 0
    s.acc_te = 0
    s.tl_lp = 0
    s.i_alpha = 0
    s.i_beta = 0
    s.i_d = 0
    s.i_q = 0
    s.i_d_lf = 0
    s.i_q_lf = 0
    s.i_qh = 0
    s.vq_drive_1 = 0
    s.vq_drive_2 = 0
    s.id_ref = 0
    s.iq_ref = 0
    s.iq_cmd = 0
    s.v_d = 0
    s.v_q = 0
    s.v_alpha = 0
    s.v_beta = 0
    s.te_hat = 0
    s.slow_count = 0
    s.acc_n = 0
    for k in range(6):
        s.obs_vec[k] = 0
    s.actor_out[0] = 0
    for k in range(2 * MLP_MAX_WIDTH):
        s.mlp_scratch[k] = 0
    s.acc_e = 0
    s.acc_vq = 0
    s.mode = DETECT if c.startup_on == 1 else HFI
    s.blend = 0
    s.vh_app = 0 if c.startup_on == 1 else s.vh.vh
    s.e_emf = 0
    s.hold = 0
    s.settle = 0
    _snap_clear(s.snap_new)
    _snap_clear(s.snap_ok)
    s.vdc_lp = np.int64(c.svpwm.v_dc) << np.int64(16)
    s.k_vdc = VDC_ONE
    s.v_lim_link = c.v_lim
    s.v_dt_link = c.emf.v_dt
    s.vdc_seeded = 0
    return st


@_jit
def vdc_cfg_ok(c) -> bool:
    """The DC-link measurement's cfg (vdc_on 0 or 1; when 1: vdc_gain > 0, vdc_shift 1..15,
    svpwm.v_dc / 4 <= vdc_min <= svpwm.v_dc <= vdc_max <= 2 svpwm.v_dc: k_vdc <= 4, r_vdc <= 2
    in Q16)."""
    if c.vdc_on == 0:
        return True
    v_nom = np.int64(c.svpwm.v_dc)
    ok = c.vdc_on == 1 and c.vdc_gain > 0 and 1 <= c.vdc_shift <= 15
    ok = ok and 4 * np.int64(c.vdc_min) >= v_nom and c.vdc_min <= v_nom
    return ok and c.vdc_max >= v_nom and np.int64(c.vdc_max) <= 2 * v_nom


@_jit
def vdc_sample(s, c, code) -> None:
    """One tick of the DC-link low-pass: vdc_lp += (code vdc_gain - vdc_lp) 2^-vdc_shift (Q26
    V; code the ADC code, 0..65535); the first sample after init sets vdc_lp (so the slow task
    of the first tick, and the start-up pulses, have the link's factors: pulses of unequal
    amplitude while the filter settled would bias the detected angle)."""
    x = np.int64(code) * np.int64(c.vdc_gain)
    if s.vdc_seeded == 0:
        s.vdc_lp = x
        s.vdc_seeded = 1
    else:
        s.vdc_lp = s.vdc_lp + rshift_round(x - s.vdc_lp, c.vdc_shift)


@_jit
def vdc_update(s, c) -> None:
    """The slow task's DC-link step (vdc_on): V_meas = vdc_lp in Q10 V; below vdc_min it trips
    VDC_LOW when the supervisor is on (and no fault is latched yet); clamped to [vdc_min,
    vdc_max], it gives k_vdc = V_nom 2^16 / V_meas and r_vdc = V_meas 2^16 / V_nom (truncating
    divisions, Q16), and by r_vdc the link's v_lim_link and v_dt_link (Q10 V, rounded)."""
    v = rshift_round(s.vdc_lp, 16)
    if v < c.vdc_min and c.fault.enabled != 0 and s.mode != FAULT:
        fault.latch(s.fault, fault.VDC_LOW)
        _trip(s)
    v = min(max(v, np.int64(c.vdc_min)), np.int64(c.vdc_max))
    v_nom = np.int64(c.svpwm.v_dc)
    s.k_vdc = (v_nom << np.int64(16)) // v
    r_vdc = (v << np.int64(16)) // v_nom
    s.v_lim_link = rshift_round(np.int64(c.v_lim) * r_vdc, 16)
    s.v_dt_link = rshift_round(np.int64(c.emf.v_dt) * r_vdc, 16)


@_jit
def _snap_clear(p) -> None:
    """Zero a snapshot (age 0: none held)."""
    p.integ = 0
    p.theta = 0
    p.w = 0
    p.tl = 0
    p.blend = 0
    p.age = 0


@_jit
def emf_used(c) -> bool:
    """True if the back-EMF observer can affect an output: the handover may blend its angle in
    (c.ho.enabled) or the lock-loss detector may read it and reseed from it (c.lock.enabled)."""
    return c.ho.enabled != 0 or c.lock.enabled != 0


@_jit
def torque_estimate(c, i_d, i_q) -> np.int64:
    """T_e_hat = 1.5 n_p (psi_f i_q + (L_d - L_q) i_d i_q) with nominal parameters, Q10 N·m."""
    t = rshift_round(np.int64(i_q) * np.int64(c.k_t), 16)
    t += rshift_round(rshift_round(np.int64(i_d) * np.int64(i_q), 10) * np.int64(c.k_rel), 24)
    return sat32(t)


@_jit
def form_obs(s, c, out) -> None:
    """Write the observation int16[6] (formats.Q_OBS) from the block sums into out (no state
    change; the slow task stores it in s.obs_vec, an environment may call it to peek)."""
    k = np.int64(c.k_avg)
    i_d = rshift_round(s.acc_id * k, 16)
    i_q = rshift_round(s.acc_iq * k, 16)
    w = rshift_round(s.acc_w * k, 16)
    te = rshift_round(s.acc_te * k, 16)
    out[0] = sat16(rshift_round(i_d, 2))
    out[1] = sat16(rshift_round(i_q, 2))
    out[2] = sat16(rshift_round(w * np.int64(c.k_obs_w), 30))
    out[3] = sat16(te)
    out[4] = sat16(np.int64(s.obs.tl))
    out[5] = sat16(np.int64(s.vh.vh) << np.int64(2))


@_jit
def slow_step(s, c, actor, w_ref, vh_cmd) -> None:
    """The 1 ms task: observation, speed PI -> i_q*, amplitude law (the actor's dV_h under
    policy ACTOR), demodulator 1/V_h."""
    form_obs(s, c, s.obs_vec)
    k = np.int64(c.k_avg)
    w_avg = rshift_round(s.acc_w * k, 16)
    iq_avg = rshift_round(s.acc_iq * k, 16)
    if s.acc_n == 0:
        w_avg = np.int64(s.obs.w)
    acc_e = s.acc_e
    acc_vq = s.acc_vq
    s.acc_id = 0
    s.acc_iq = 0
    s.acc_w = 0
    s.acc_te = 0
    s.acc_e = 0
    s.acc_vq = 0
    s.acc_n = 0
    if s.mode == DETECT:
        s.iq_ref = 0
    else:
        w_fb = speed_feedback(s, w_avg)
        iq = pi.step(s.w_pi, c.w_pi, speed_error(s, c, np.int64(w_ref) - w_fb, w_ref))
        iq += tl_feedforward(s, c)
        if s.hold > 0:
            _load_hold(s, c)
            iq += rshift_round(np.int64(s.obs.tl) * np.int64(c.k_tl_hold), 16)
        lim = np.int64(c.w_pi.out_max)
        s.iq_ref = min(max(iq, -lim), lim)
    s.id_ref = 0
    if c.vh.policy == vh_law.ACTOR:
        mlp.step(actor, s.obs_vec, s.mlp_scratch, s.actor_out)
        cmd = vh_law.actor_cmd(c.vh, s.actor_out[0])
        dvh = vh_law.command_dvh(s.vh, c.vh, cmd, iq_avg, w_avg)
    else:
        dvh = vh_law.target_dvh(s.vh, c.vh, iq_avg, w_avg, vh_cmd)
    vh = vh_law.step(s.vh, c.vh, dvh, iq_avg)
    if c.injection == SQUARE:  # the other demodulator's gain keeps its init value
        sqdemod.set_vh(s.sq, c.sq, vh)
    else:
        demod.set_vh(s.demod, c.demod, vh)
    if s.mode != DETECT:
        s.blend = handover.weight(c.ho, s.blend, w_avg, iq_avg)
        if c.lock.enabled != 0:  # (disabled, lockloss.step acts never and changes nothing)
            _supervise(s, c, acc_e, acc_vq, w_avg, iq_avg)
    s.vh_app = rshift_round(np.int64(s.vh.vh) * (handover.ONE - np.int64(s.blend)), 15)
    if s.mode == DETECT:
        s.vh_app = 0  # no carrier during the start-up pulses
    else:
        s.mode = HFI if s.blend == 0 else (EMF if s.blend == handover.ONE else BLEND)
        if c.fault.enabled != 0:
            e_hfi = s.sq.e if c.injection == SQUARE else s.demod.e
            code = fault.step(
                s.fault, c.fault, w_avg, w_ref, s.lock.events, e_hfi, s.e_emf, s.blend
            )
            if code != fault.NONE:
                _trip(s)
    if c.vdc_on != 0:
        vdc_update(s, c)


@_jit
def speed_feedback(s, w_avg) -> np.int64:
    """The speed the speed PI holds to w* (BAPT): w_avg (the block mean of the observer's
    w_hat, BAPT) blended toward the back-EMF observer's PLL speed s.emf.w by the handover
    weight (the last slow task's), w_avg + (emf.w − w_avg) blend >> 15. The observer's w_hat
    follows a load step through its 30 Hz triple pole (obs_bw_hz: the carrier's noise bounds
    it); the EMF PLL (emf_pll_hz, 100 Hz) sees the step within a few ms, so above the handover
    band the speed loop answers an overhauling step sooner (Table 1, 0.8 T_n to 0.8 T_n the
    other way at 290 rpm: w_hat 76 rad/s e behind the rotor 5 ms after the step; with
    speed_gain_emf 4 this feedback cuts the campaign's runaways without model, noise and sag
    errors on its first 128 table1 cases from 43 to 26, ipm48 22 to 14). At blend 0
    (HFI, or the handover off: the paper's setup) it is w_avg exactly."""
    return np.int64(w_avg) + rshift_round(
        (np.int64(s.emf.w) - np.int64(w_avg)) * np.int64(s.blend), 15
    )


@_jit
def speed_error(s, c, err, w_ref) -> np.int64:
    """The speed PI's input (BAPT): err (w* - speed_feedback, BAPT); when it brakes an overspeed
    (err of the sign opposite to w_ref, BAPT), plus its part beyond ±k_w_db times a gain that goes
    from 0 at blend 0 to k_w_emf / 256 - 1 at blend ONE, linear in the handover weight (the
    last slow task's). Above the handover band w_hat comes from the back-EMF observer, whose
    noise is far below the carrier's, and i_q* may change fast without the demodulator
    reading it as angle error: a higher gain there stops an overhauling load step sooner.
    Only on an overspeed (a runaway's side; an underspeed or w_ref 0 keeps gain 1): with the
    controller's model errors a higher gain both ways costs lock losses (CtrlPars)."""
    e = np.int64(err)
    if not ((e < 0 and w_ref > 0) or (e > 0 and w_ref < 0)):
        return e
    db = np.int64(c.k_w_db)
    excess = e - min(max(e, -db), db)
    g = rshift_round((np.int64(c.k_w_emf) - 256) * np.int64(s.blend), 15)
    return e + rshift_round(excess * g, 8)


@_jit
def tl_feedforward(s, c) -> np.int64:
    """The speed loop's load feed-forward (CtrlPars.tl_ff), Q10 A added to i_q*: T_L_hat
    low-passed by a first-order IIR per slow task, tl_lp += (T_L_hat 2^16 - tl_lp) 2^-tl_ff_shift
    (Q26 N·m; time constant about 2^shift slow tasks), times 1 / K_t (k_tl_iq, 0 when off).
    The low-pass takes out the observer noise T_L_hat carries (it follows the HF angle error
    at the observer's bandwidth); an overhauling load step still gets its torque long before
    the speed PI's integrator builds it."""
    x = np.int64(s.obs.tl) << np.int64(16)
    s.tl_lp = s.tl_lp + rshift_round(x - s.tl_lp, c.tl_ff_shift)
    return rshift_round(rshift_round(s.tl_lp, 16) * np.int64(c.k_tl_iq), 16)


@_jit
def _trip(s) -> None:
    """Enter the safe state: mode FAULT, no current commands, no carrier (fault.py)."""
    s.mode = FAULT
    s.id_ref = 0
    s.iq_ref = 0
    s.iq_cmd = 0
    s.id_pi.integ = 0
    s.iq_pi.integ = 0
    s.w_pi.integ = 0
    s.blend = 0
    s.vh_app = 0


@_jit
def restart(s, c, actor) -> bool:
    """The documented restart after a fault: if fault.restart_ok (a fault latched and the rotor
    at rest for c.fault.n_rest slow tasks), re-initialize the controller (init: every state
    field, the fault cleared, the start-up pulses first when c.startup_on) and return True;
    otherwise change nothing and return False. c and actor as given to the init that
    succeeded (the re-init then succeeds again)."""
    if not fault.restart_ok(s.fault, c.fault):
        return False
    init(s, c, actor)
    return True


@_jit
def _fault_tick(s, c, out) -> None:
    """A FAULT tick: the zero voltage vector (every duty 50 %); on the slow task's tick the
    rest count from this tick's measured current."""
    if s.slow_count == 0:
        fault.rest(s.fault, c.fault, s.i_alpha, s.i_beta)
        s.slow_count = c.n_slow - 1
    else:
        s.slow_count = s.slow_count - 1
    _zero_vector(s, c, out)


@_jit
def _zero_vector(s, c, out) -> None:
    """The safe state's output: zero voltage commanded, every duty 50 %."""
    s.v_d = 0
    s.v_q = 0
    s.v_alpha = 0
    s.v_beta = 0
    svpwm.step(c.svpwm, 0, 0, out.duty)


@_jit
def _load_hold(s, c) -> None:
    """One slow task of the start-up load hold: after the pulses a load already on the shaft
    (a hanging load) would roll the rotor back until the speed loop's integrator has built up
    its torque, so for n_hold slow tasks T_L_hat / K_t is added to i_q*; on the last one it is
    handed to the speed integrator (bumpless), and the loop goes on without it."""
    s.hold = s.hold - 1
    if s.hold == 0:
        ff = rshift_round(np.int64(s.obs.tl) * np.int64(c.k_tl_hold), 16)
        sh = np.int64(c.w_pi.ki_shift)
        top = np.int64(c.w_pi.out_max) << sh
        low = np.int64(c.w_pi.out_min) << sh
        s.w_pi.integ = min(max(s.w_pi.integ + (ff << sh), low), top)


@_jit
def _supervise(s, c, acc_e, acc_vq, w_avg, iq_avg) -> None:
    """The lock-loss detector of the slow task and its action (lockloss.py), from the block
    sums of |e_HFI| and v_q (acc_e, acc_vq) and the block means w_avg (BAPT) and iq_avg (Q10
    A); the means of v_q and i_q give the back-EMF seen in the estimated frame."""
    k = np.int64(c.k_avg)
    e_abs = rshift_round(acc_e * k, 16)
    vq_avg = rshift_round(acc_vq * k, 16)
    diff = angle_diff(s.emf.theta, s.obs.theta)
    e_q = vq_avg - rshift_round(iq_avg * np.int64(c.emf.k_r), 16)
    v_emf = rshift_round(w_avg * np.int64(c.k_psi), 24)
    checked = s.lock.holdoff == 0
    trusted = np.int64(1 if 0 < s.snap_ok.age <= c.lock.roll_age else 0)
    act = lockloss.step(
        s.lock, c.lock, e_abs, s.obs.tl, w_avg, diff, s.blend, e_q, v_emf, iq_avg, trusted
    )
    _snapshot(s, c, checked and act == lockloss.NONE and s.lock.n_pol + s.lock.n_tl == 0
              and s.lock.n_e + s.lock.n_emf == 0)  # fmt: skip
    if act == lockloss.ROLLBACK:
        _rollback(s, c)
    elif act == lockloss.FLIP:
        _realign(s, c, np.int64(s.obs.theta) + HALF_TURN, np.int64(s.obs.w))
    elif act == lockloss.RESEED:
        _realign(s, c, np.int64(s.emf.theta), np.int64(s.emf.w))
    elif act == lockloss.PIN:
        emf.pin(s.emf, s.i_alpha, s.i_beta, s.obs.theta, s.obs.w)
    elif act == lockloss.REACQUIRE:
        s.mode = DETECT
        startup.start(s.su, s.obs.theta)
        s.iq_ref = 0


@_jit
def _snapshot(s, c, clean) -> None:
    """The slow task's snapshots after the detector ran: when the block that just ended passed
    every check (clean: checked, no action, no condition counting), snap_ok takes snap_new, the
    state at that block's start; snap_ok ages by one slow task (up to roll_age + 1: then too
    old for ROLLBACK); snap_new takes the state now."""
    if clean:
        s.snap_ok.integ = s.snap_new.integ
        s.snap_ok.theta = s.snap_new.theta
        s.snap_ok.w = s.snap_new.w
        s.snap_ok.tl = s.snap_new.tl
        s.snap_ok.blend = s.snap_new.blend
        s.snap_ok.age = 0
    if 0 < s.snap_ok.age <= c.lock.roll_age or clean:
        s.snap_ok.age = s.snap_ok.age + 1
    s.snap_new.integ = s.w_pi.integ
    s.snap_new.theta = s.obs.theta
    s.snap_new.w = s.obs.w
    s.snap_new.tl = s.obs.tl
    s.snap_new.blend = s.blend


@_jit
def _rollback(s, c) -> None:
    """ROLLBACK: the estimate restarts from snap_ok, its angle carried forward at its speed
    over the age (snap_ok.w n_slow age), the speed integrator, the load estimate and the
    handover weight from it too (the torque the loop held then: bumpless), i_q* its
    integrator's, the EMF observer pinned to the new estimate. The snapshots are used up."""
    integ = s.snap_ok.integ
    w = np.int64(s.snap_ok.w)
    tl = np.int64(s.snap_ok.tl)
    adv = wrap_u32(wrap_u32(w * np.int64(c.n_slow)) * np.int64(s.snap_ok.age))
    s.blend = s.snap_ok.blend
    _realign(s, c, np.int64(s.snap_ok.theta) + adv, w)
    s.obs.tl_acc = tl << np.int64(16)
    s.obs.tl = sat32(tl)
    s.tl_lp = tl << np.int64(16)
    s.w_pi.integ = integ
    iq = integ >> np.int64(c.w_pi.ki_shift)
    s.iq_ref = sat32(iq)
    s.iq_cmd = sat32(iq)
    emf.pin(s.emf, s.i_alpha, s.i_beta, s.obs.theta, s.obs.w)


@_jit
def _realign(s, c, theta, w) -> None:
    """The estimate jumps to (theta (binary angle), w (BAPT)): the observer's load estimate
    (and its low-pass), the current and speed integrators, i_q*, the filters and the
    demodulator restart from zero (they hold the old frame); V_h, the carrier, the handover
    weight and the EMF observer stay. The measured d, q currents of this tick are turned into
    the new frame."""
    s.obs.theta = wrap_u32(theta)
    s.obs.w_acc = np.int64(w) << np.int64(16)
    s.obs.w = sat32(w)
    s.obs.tl_acc = 0
    s.obs.tl = 0
    s.tl_lp = 0
    s.id_pi.integ = 0
    s.iq_pi.integ = 0
    s.w_pi.integ = 0
    s.iq_ref = 0
    s.iq_cmd = 0
    bpf.init(s.bpf_d, c.bpf)
    bpf.init(s.bpf_q, c.bpf)
    bpf.init(s.bpf_h, c.bpf_h)
    s.demod.y = 0
    s.demod.e = 0
    i_d, i_q = transforms.park(s.i_alpha, s.i_beta, s.obs.theta)
    s.i_d = i_d
    s.i_q = i_q
    s.i_d_lf = i_d
    s.i_q_lf = i_q
    s.sq.y = 0
    s.sq.e = 0
    s.sq.i1 = i_q
    s.sq.i2 = i_q
    s.vq_drive_1 = 0
    s.vq_drive_2 = 0
    s.settle = SETTLE_TICKS
    _snap_clear(s.snap_new)
    _snap_clear(s.snap_ok)


@_jit
def step(s, c, actor, inp, out) -> None:
    """One control tick: inp (ctrl_in_t record) -> out.duty; every estimate stays in s.
    actor: the MlpModel of policy ACTOR (mlp.EMPTY otherwise), as given to init."""
    g = np.int64(c.adc_gain)
    ia = rshift_round((np.int64(inp.adc[0]) - c.adc_offset[0]) * g, 16)
    ib = rshift_round((np.int64(inp.adc[1]) - c.adc_offset[1]) * g, 16)
    ic = rshift_round((np.int64(inp.adc[2]) - c.adc_offset[2]) * g, 16)
    al, be = transforms.clarke(ia, ib, ic)
    theta = np.int64(s.obs.theta)
    i_d, i_q = transforms.park(al, be, theta)
    if c.injection == SQUARE:  # the two-tap mean is zero at f_s / 2
        i_d_lf = rshift_round(i_d + np.int64(s.i_d), 1)
        i_q_lf = rshift_round(i_q + np.int64(s.i_q), 1)
        i_qh = np.int64(0)
    else:  # the notch takes the carrier out
        i_d_lf = i_d - bpf.step(s.bpf_d, c.bpf, i_d)
        i_q_lf = i_q - bpf.step(s.bpf_q, c.bpf, i_q)
        i_qh = bpf.step(s.bpf_h, c.bpf_h, i_q - np.int64(s.i_q) - q_step_predicted(s, c))
    te = torque_estimate(c, i_d_lf, i_q_lf)
    s.i_alpha = al
    s.i_beta = be
    s.i_d = i_d
    s.i_q = i_q
    s.i_d_lf = i_d_lf
    s.i_q_lf = i_q_lf
    s.i_qh = i_qh
    s.te_hat = te
    if c.vdc_on != 0:
        vdc_sample(s, c, inp.adc_vdc)
    out.fault = s.fault.code
    if s.mode == FAULT:
        _fault_tick(s, c, out)
        return
    use_emf = emf_used(c)
    if use_emf:
        emf.step(s.emf, c.emf, al, be, np.int64(s.v_dt_link), np.int64(s.blend))

    if s.slow_count == 0:
        slow_step(s, c, actor, inp.w_ref, inp.vh_cmd)
        s.slow_count = c.n_slow - 1
    else:
        s.slow_count = s.slow_count - 1
    if s.mode == FAULT:  # tripped in this slow task
        out.fault = s.fault.code
        _zero_vector(s, c, out)
        return
    s.acc_id += i_d_lf
    s.acc_iq += i_q_lf
    s.acc_w += s.obs.w
    s.acc_te += te
    s.acc_n += 1
    phase = carrier.step(s.carrier, c.carrier)
    if s.mode == DETECT:
        _detect_tick(s, c, al, be, theta, out)
        return

    s.iq_cmd = s.iq_cmd + rshift_round(np.int64(s.iq_ref) - s.iq_cmd, c.iq_filt_shift)
    sq_sign = np.int64(s.sq.sign)
    if c.injection == SQUARE:
        e_hfi = sqdemod.step(s.sq, c.sq, i_q)
    else:
        e_hfi = demod.step(s.demod, c.demod, i_qh, phase)
    if s.settle > 0:  # the band-pass and the demodulator restart from zero: their first
        s.settle = s.settle - 1  # ticks answer the jump of the frame, not the angle
        e_hfi = np.int64(0)
    if c.lock.enabled != 0:  # the sums only the lock-loss detector reads
        s.acc_e += abs(e_hfi)
    e = e_hfi
    if use_emf:
        # s.obs.theta: this tick's theta unless the slow task just re-aligned the estimate
        e_emf = sat16(rshift_round(angle_diff(s.emf.theta, s.obs.theta) * K_RAD_Q15, 30))
        s.e_emf = e_emf
        # e_hfi + blend (e_emf - e_hfi) with the fade: the carrier's fade takes (1 - blend)
        # of the HF signal but none of its noise (handover.py); e_hfi + blend e_emf without
        d = np.int64(e_emf) - (e if c.ho.fade_hfi != 0 else np.int64(0))
        e += rshift_round(np.int64(s.blend) * d, 15)

    w = np.int64(s.obs.w)
    wld = rshift_round(w * np.int64(c.k_ld), 24)
    wlq = rshift_round(w * np.int64(c.k_lq), 24)
    ff_d = -rshift_round(wlq * i_q_lf, 16)
    ff_q = rshift_round(wld * i_d_lf, 16) + rshift_round(w * np.int64(c.k_psi), 24)
    # voltage limit: a circle of radius v_lim - V_h for (v_d*, v_q*), so the carrier always
    # fits; each PI is limited to what its axis may use after its decoupling term (anti-windup)
    # and a vector outside the circle is scaled back, keeping its angle
    vmax = max(np.int64(s.v_lim_link) - np.int64(s.vh_app), np.int64(1))  # the real link's
    pd = pi.step_lim(s.id_pi, c.id_pi, np.int64(s.id_ref) - i_d_lf, -vmax - ff_d, vmax - ff_d)
    pq = pi.step_lim(s.iq_pi, c.iq_pi, np.int64(s.iq_cmd) - i_q_lf, -vmax - ff_q, vmax - ff_q)
    v_d = clamp(pd + ff_d, vmax)
    v_q = clamp(pq + ff_q, vmax)
    # isqrt(v_d^2 + v_q^2) > vmax exactly when v_d^2 + v_q^2 >= (vmax + 1)^2: the root only on
    # the scale-back branch
    mag = v_d * v_d + v_q * v_q
    if mag > vmax * vmax + 2 * vmax:
        mag = isqrt(mag)
        v_d = mul_div_trunc(v_d, vmax, mag)
        v_q = mul_div_trunc(v_q, vmax, mag)
    if c.injection == SQUARE:
        v_d += sq_sign * np.int64(s.vh_app)
    else:
        v_d += rshift_round(np.int64(s.vh_app) * sin_q15(phase), 15)
    s.v_d = v_d
    s.v_q = v_q
    s.vq_drive_2 = s.vq_drive_1
    s.vq_drive_1 = sat32(v_q - ff_q)
    if c.lock.enabled != 0:
        s.acc_vq += v_q

    adv = rshift_round(w * np.int64(c.k_adv), 8)
    v_al, v_be = transforms.inv_park(v_d, v_q, theta + adv)
    s.v_alpha = v_al
    s.v_beta = v_be
    _modulate(s, c, v_al, v_be, out)
    if use_emf:
        emf.command(s.emf, v_al, v_be)
        if s.blend == 0:
            emf.pin(s.emf, al, be, theta, w)

    observer.step(s.obs, c.obs, e, te)


@_jit
def q_step_predicted(s, c) -> np.int64:
    """The step of the q current over the last tick that the q voltage explains, Q10 A: the
    voltage equation's (v_q* − ff_q − R̂_s i_q) T_s / L̂_q for the command that drove it,
    c.emf.delay + 1 ticks ago (the inverter's computation delay, as the EMF observer takes it:
    vq_drive_1 or _2, Q10 V; R̂_s i_q with the notched i_q of the last tick and c.emf.k_r, Q16
    ohm; T_s / L̂_q k_vpred, Q16 A per V; 0 when k_vpred is 0). The demodulator's band-pass
    takes the measured step less this one. The carrier's own response stays (its voltage is
    along d̂, not in v_q*); what goes is the q current the current loop drives, above all its
    PI's answer to the measurement noise, which has a part in the band-pass's band and reads as
    angle error. Measured (HFI alone, 100 rpm, loads 0 and ±0.5 T_n, current noise x 3; mean
    RMS angle error): table1 8.56 -> 7.80° e, saturated 8.83 -> 7.83, ipm48 1.78 -> 1.74,
    hub48 1.62 -> 1.66 (tests/test_hfi_v_pred.py); on the fault campaign cases with a true lock
    loss 322 -> 250 (docs/results/campaign/README.md). An error of L̂_q or R̂_s leaves that share
    of the step."""
    if c.k_vpred == 0:
        return np.int64(0)
    v = np.int64(s.vq_drive_1) if c.emf.delay == 0 else np.int64(s.vq_drive_2)
    v -= rshift_round(np.int64(s.i_q_lf) * np.int64(c.emf.k_r), 16)
    return rshift_round(v * np.int64(c.k_vpred), 16)


@_jit
def _modulate(s, c, v_al, v_be, out) -> None:
    """The duties that apply the commanded (v_al, v_be) (Q10 V) on the measured link: the
    command scaled by k_vdc (V_nom / V_meas) into the modulator, whose duties assume V_nom."""
    k = np.int64(s.k_vdc)
    a = sat32(rshift_round(np.int64(v_al) * k, 16))
    b = sat32(rshift_round(np.int64(v_be) * k, 16))
    svpwm.step(c.svpwm, a, b, out.duty)


@_jit
def _detect_tick(s, c, al, be, theta, out) -> None:
    """A DETECT tick: the start-up pulse of this tick (alpha, beta voltage straight to the
    modulator, the observer held); when the sequence completes, the estimate is set to its
    angle at standstill, both demodulators' normalization takes the measured HF loop gain
    (startup.py hfi_gain), the back-EMF observer the L_q the pulses measured (_take_lq), and
    the mode becomes HFI."""
    done = startup.step(s.su, c.su, al, be)
    v_al = np.int64(s.su.v[0])
    v_be = np.int64(s.su.v[1])
    v_d, v_q = transforms.park(v_al, v_be, theta)
    s.v_d = v_d
    s.v_q = v_q
    s.v_alpha = v_al
    s.v_beta = v_be
    _modulate(s, c, v_al, v_be, out)
    use_emf = emf_used(c)
    if use_emf:
        emf.command(s.emf, v_al, v_be)
    if done == 1:
        _realign(s, c, np.int64(s.su.theta), np.int64(0))
        _take_lq(s, c)
        if use_emf:
            emf.pin(s.emf, al, be, s.obs.theta, 0)
        s.demod.scale = s.su.hfi_gain  # the carrier signal the pulses measured (startup.py)
        s.sq.scale = s.su.hfi_gain
        if c.injection == SQUARE:
            sqdemod.set_vh(s.sq, c.sq, s.vh.vh)
        else:
            demod.set_vh(s.demod, c.demod, s.vh.vh)
        s.blend = 0
        s.vh_app = s.vh.vh
        s.mode = HFI
        s.lock.holdoff = c.lock.n_holdoff  # the filters and the observer settle first
        s.hold = c.n_hold


@_jit
def _take_lq(s, c) -> None:
    """After the start-up pulses: the back-EMF observer's L_q (emf.k_lq) is the cfg's times the
    motor's L_q over the model's the pulses measured (su.lq_gain, Q16; startup.py, L_q), from
    the cfg's, so a repeated start-up does not compound it. (The q step prediction keeps the
    model's L_q: with the measured one, Table 1 with d-axis saturation and a model L_q 20 % low
    at noise x 2 had the lock-loss detector flip a good estimate at standstill from one of
    eight start angles, tests/test_hfi_gain.py; with the model's none.)"""
    s.emf.k_lq = sat32(rshift_round(np.int64(c.emf.k_lq) * np.int64(s.su.lq_gain), 16))


@_jit
def step_all(states, cfgs, actor, inps, outs) -> None:
    """step() for every motor: states, cfgs, inps, outs are arrays of the record types; one
    actor model (or mlp.EMPTY) for all."""
    for k in range(states.shape[0]):
        step(states[k], cfgs[k], actor, inps[k], outs[k])


@_jit
def init_masked(states, cfgs, actor, mask, status) -> None:
    """init() on the motors where mask (bool array) is set; status receives their status (the
    others' entries are left as they are)."""
    for k in range(states.shape[0]):
        if mask[k]:
            status[k] = init(states[k], cfgs[k], actor)


@_jit
def form_obs_all(states, cfgs, out) -> None:
    """form_obs() for every motor into out (int16 (n, 6)); no state change."""
    for k in range(states.shape[0]):
        form_obs(states[k], cfgs[k], out[k])
