/*
 * fw_types.h - the status fw_ctrl_init returns; Python twin: ctrl.STATUS_NAMES
 * (sim/fw_ref/ctrl.py), same codes. Blocks' own init functions return 0 (ok) or 1 (bad cfg).
 */
#ifndef FW_TYPES_H
#define FW_TYPES_H

/* cffi-begin */
/** Result of fw_ctrl_init: the first invalid part of the cfg, in this order. */
typedef enum {
    FW_OK = 0,           /* cfg valid, state reset */
    FW_ERR_PI = 1,       /* current or speed PI cfg */
    FW_ERR_BPF = 2,      /* band-pass cfg */
    FW_ERR_CARRIER = 3,  /* carrier cfg */
    FW_ERR_DEMOD = 4,    /* demodulator cfg */
    FW_ERR_OBSERVER = 5, /* observer cfg */
    FW_ERR_VH = 6,       /* amplitude law cfg */
    FW_ERR_CTRL = 7,     /* controller cfg (n_slow, ADC gain, voltage limit, SVPWM) */
    FW_ERR_ACTOR = 8     /* policy actor without a model of n_in 5 or 6, n_out 1, width
                            <= FW_CTRL_MLP_MAX_WIDTH */
} fw_status_t;
/* cffi-end */

#endif /* FW_TYPES_H */
