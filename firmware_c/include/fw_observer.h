/*
 * fw_observer.h - angle/speed/load tracking observer (type-2 PLL with torque feed-forward);
 * Python twin: sim/fw_ref/observer.py. Per tick, forward Euler (e ~ theta - theta_hat):
 *   theta += w + rshift_round(k_theta e, 15)                         (uint32 binary angle)
 *   w_acc += k_w e + k_acc (T_e_hat - T_L_hat), |w_acc| <= w_max 2^16  (BAPT Q16)
 *   tl_acc -= k_tl e, |tl_acc| <= tl_max 2^16                          (Q26 N·m)
 *   w = rshift_round(w_acc, 16) (BAPT), tl = rshift_round(tl_acc, 16) (Q10 N·m)
 */
#ifndef FW_OBSERVER_H
#define FW_OBSERVER_H

#include <stdint.h>

#include "fw_types.h"

/* cffi-begin */
typedef struct {
    int32_t k_theta; /* k_theta T_s, binary angle per rad of error, applied >> 15 */
    int32_t k_w;     /* k_w T_s^2 2^32/(2 pi) 2^16 / 2^15: BAPT Q16 per Q15 rad */
    int32_t k_acc;   /* (n_p/J) T_s^2 2^32/(2 pi) 2^16 / 2^10: BAPT Q16 per Q10 N·m */
    int32_t k_tl;    /* k_tl T_s 2^26 / 2^15: Q26 N·m per Q15 rad */
    int32_t w_max;   /* |w_hat| limit, BAPT */
    int32_t tl_max;  /* |T_L_hat| limit, Q10 N·m */
} fw_observer_cfg_t;

typedef struct {
    int64_t w_acc;  /* speed estimate, BAPT Q16 */
    int64_t tl_acc; /* load torque estimate, Q26 N·m */
    uint32_t theta; /* estimated electrical angle, binary angle */
    int32_t w;      /* estimated electrical speed, BAPT */
    int32_t tl;     /* estimated load torque, Q10 N·m */
} fw_observer_state_t;

/** theta_hat = w_hat = T_L_hat = 0; FW_ERR_OBSERVER if a gain is negative or a limit <= 0,
 * else FW_OK. */
fw_status_t fw_observer_init(fw_observer_state_t *s, const fw_observer_cfg_t *c);

/** Advance one tick with angle error e (Q15 rad; the controller's is within +-2^16) and
 * torque estimate te_hat (Q10 N·m). */
void fw_observer_step(fw_observer_state_t *s, const fw_observer_cfg_t *c, int32_t e,
                      int32_t te_hat);
/* cffi-end */

#endif /* FW_OBSERVER_H */
