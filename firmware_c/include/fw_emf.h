/*
 * fw_emf.h - back-EMF observer: the active flux by the voltage model with a magnitude
 * correction (Boldea et al., IEEE Trans. Power Electron. 23(5), 2008; Ortega et al., IEEE
 * Trans. Control Syst. Technol. 19(3), 2011) and its own PLL; Python twin: sim/fw_ref/emf.py
 * (the specification; read its module docstring). Per tick: fw_emf_step with the currents
 * measured at this tick, then fw_emf_command with the voltage commanded at this tick;
 * fw_emf_pin sets the flux to what an angle and the currents imply. While motoring the
 * correction's rate is capped in proportion to the speed (fw_emf_gain): above a loop gain of
 * one the magnitude correction turns the angle away (sim/fw_ref/emf.py, "The loop-gain cap").
 */
#ifndef FW_EMF_H
#define FW_EMF_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
typedef struct {
    int32_t k_ts;    /* T_s 2^36: rshift_round(v (Q10 V) k_ts, 16) = v T_s in Q30 Wb */
    int32_t k_r;     /* R_s, Q16 ohm: rshift_round(i k_r, 16) = R_s i in Q10 V */
    int32_t k_lq;    /* L_q 2^28: rshift_round(i (Q10 A) k_lq, 8) = L_q i in Q30 Wb */
    int32_t k_g;     /* (gamma/2) T_s, Q16 (gamma in 1/(Wb^2 s)), at most 2^24 */
    int32_t psi_f;   /* psi_f, Q30 Wb */
    int32_t x_max;   /* |x| limit per axis, Q30 Wb */
    int32_t pll_kp;  /* PLL angle gain 2 zeta w_n T_s, Q16 */
    int32_t pll_ki;  /* PLL speed gain w_n^2 T_s^2, Q16 (BAPT Q16 per binary angle) */
    int32_t w_max;   /* |w| limit of the PLL, BAPT */
    int32_t delay;   /* computation delay in ticks (0 or 1) */
    int32_t v_dt;    /* dead-time voltage V_dc t_dead / T_s, Q10 V (0: no correction) */
    int32_t k_idead; /* rshift_round(i (Q10 A) k_idead, 16) = i / i_dead in Q15 */
    int32_t k_sal; /* (L_d - L_q) / psi_f, Q20 per A: lambda - psi_f = (i.eta >> 10) k_sal >> 20 */
    int32_t k_gw;  /* k_g's speed cap per BAPT of |w|, Q16: k_g <= |w| k_gw >> 16 */
    int32_t psi_shift; /* psi's rate, 2^-psi_shift of the correction's (1..15; 0: off) */
    int32_t psi_lo;    /* lower clamp of psi, Q30 Wb (0 < psi_lo <= psi_f) */
    int32_t psi_hi;    /* upper clamp of psi, Q30 Wb (psi_f <= psi_hi <= 2 psi_f) */
    int32_t i_psi;     /* psi adapts while |i| < i_psi, Q10 A (>= 0) */
} fw_emf_cfg_t;

typedef struct {
    int64_t x_al;       /* stator flux estimate, alpha, Q30 Wb */
    int64_t x_be;       /* stator flux estimate, beta, Q30 Wb */
    int64_t w_acc;      /* PLL speed, BAPT Q16 */
    int32_t v_al[2];    /* commanded alpha voltage 1 and 2 ticks ago, Q10 V */
    int32_t v_be[2];    /* commanded beta voltage 1 and 2 ticks ago, Q10 V */
    int32_t i_al;       /* alpha current of the last tick, Q10 A */
    int32_t i_be;       /* beta current of the last tick, Q10 A */
    int32_t eta_al;     /* active flux, alpha, Q20 Wb */
    int32_t eta_be;     /* active flux, beta, Q20 Wb */
    uint32_t theta;     /* angle of the active flux, binary angle */
    uint32_t pll_theta; /* PLL angle, binary angle */
    int32_t w;          /* PLL speed, BAPT */
    int32_t psi;        /* the psi_f of lambda, Q30 Wb: c->psi_f, adapted (fw_emf_adapt_psi) */
    int32_t k_lq;       /* the L_q used, c->k_lq's format: c->k_lq, or scaled by the start-up's
                           measurement (fw_ctrl.c; startup.py, L_q) */
} fw_emf_state_t;

/** Zero the state; FW_ERR_EMF if a gain or limit is out of range, else FW_OK. */
fw_status_t fw_emf_init(fw_emf_state_t *s, const fw_emf_cfg_t *c);

/** Advance over the last period with the currents measured now (Q10 A); v_dt the dead-time
 * voltage of the link now (Q10 V, 0..2^24: c->v_dt at the nominal link, fw_ctrl_step scales
 * it by the measured V_dc); free: nonzero while the observer runs free of its pin (the
 * handover weight above 0), when psi may adapt. */
void fw_emf_step(fw_emf_state_t *s, const fw_emf_cfg_t *c, int64_t i_al, int64_t i_be, int64_t v_dt,
                 int64_t free);

/** psi's step from the magnitude error err = lambda^2 - |eta|^2 (Q40 Wb^2) and the
 * correction gain g (Q16), while free (nonzero) and |i| < i_psi (the currents Q10 A):
 * psi -= rshift_round(rshift_round((psi >> 10) (err >> 10), 20) g, 16 + psi_shift) (the
 * shifts rounding), clamped to [psi_lo, psi_hi]; nothing if psi_shift is 0 (sim/fw_ref/emf.py,
 * "The psi_f it uses"). */
void fw_emf_adapt_psi(fw_emf_state_t *s, const fw_emf_cfg_t *c, int64_t err, int64_t g,
                      int64_t i_al, int64_t i_be, int64_t free);

/** The correction gain (gamma/2) T_s (Q16) at the PLL speed w (BAPT) and p = eta x i (any
 * positive scale; its sign is the torque's): k_g, motoring (p w > 0) at most |w| k_gw >> 16
 * (the loop-gain cap: sim/fw_ref/emf.py). */
int64_t fw_emf_gain(const fw_emf_cfg_t *c, int64_t w, int64_t p);

/** Keep this tick's commanded alpha, beta voltage (Q10 V) for the next steps. */
void fw_emf_command(fw_emf_state_t *s, int64_t v_al, int64_t v_be);

/** Flux = L_q i + psi e^{i theta} for the currents measured now (Q10 A) and the angle
 * theta, PLL at (theta, w (BAPT)); L_q and psi the state's (s->k_lq, the adapted psi_f). */
void fw_emf_pin(fw_emf_state_t *s, int64_t i_al, int64_t i_be, uint32_t theta, int64_t w);
/* cffi-end */

#endif /* FW_EMF_H */
