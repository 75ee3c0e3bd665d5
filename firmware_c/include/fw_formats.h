/*
 * fw_formats.h - every fixed-point format of the controller in one place; Python twin:
 * sim/fw_ref/formats.py (same numbers). FW_Q_* are numbers of fractional bits: x in Qn is
 * stored as the integer x * 2^n.
 *
 *   current   int32 Q10 A       (1 LSB = 1/1024 A)
 *   voltage   int32 Q10 V       (v_d, v_q, v_alpha, v_beta, V_h, the current PI outputs)
 *   torque    int32 Q10 N·m     (T_e_hat, T_L_hat)
 *   trig      Q15               (sin/cos table values, |x| <= 32767)
 *   error     int32 Q15 rad     (demodulated angle error ~ theta - theta_hat, int16 range)
 *   duty      uint16 Q15        (0..32768, 32768 = 1.0 = FW_DUTY_ONE)
 *   angle     uint32            binary angle, 2^32 = one electrical turn
 *   speed     int32 BAPT        binary angle per tick: rad/s = w 2 pi / (2^32 T_s)
 *   obs[6]    int16             actor observation [i_d, i_q, w_e, T_e, T_L, V_h] in
 *                               Q8 A, Q8 A, Q6 rad/s (electrical), Q10 N·m, Q10 N·m, Q12 V
 *
 * Block-internal formats (filter states, gains) are written at each struct field.
 */
#ifndef FW_FORMATS_H
#define FW_FORMATS_H

/* cffi-begin */
#define FW_Q_I       10
#define FW_Q_V       10
#define FW_Q_T       10
#define FW_Q_TRIG    15
#define FW_Q_ERR     15
#define FW_Q_DUTY    15
#define FW_DUTY_ONE  32768
#define FW_OBS_LEN   6
#define FW_Q_OBS_I_D 8
#define FW_Q_OBS_I_Q 8
#define FW_Q_OBS_W_E 6
#define FW_Q_OBS_T_E 10
#define FW_Q_OBS_T_L 10
#define FW_Q_OBS_V_H 12
/* cffi-end */

#endif /* FW_FORMATS_H */
