/*
 * fw_types.h - the one status type of the firmware: fw_ctrl_init, every block's init and
 * fw_mlp_validate return fw_status_t. Python twin: sim/fw_ref/status.py (the same names without
 * the FW_ prefix, the same numbers; status.NAMES says what each code means).
 */
#ifndef FW_TYPES_H
#define FW_TYPES_H

/* cffi-begin */
/** Result of an init or validate call: FW_OK, or the code of the part that is invalid. A block
 * init returns its own code (fw_pi_init FW_ERR_PI, ...); fw_ctrl_init returns the first invalid
 * part of the cfg in the order of the codes 1..8, 15..20; fw_mlp_validate returns
 * FW_ERR_MLP_*. */
typedef enum {
    FW_OK = 0,               /* cfg valid, state reset / model valid */
    FW_ERR_PI = 1,           /* current or speed PI cfg (fw_pi_init) */
    FW_ERR_BPF = 2,          /* band-pass cfg (fw_bpf_init) */
    FW_ERR_CARRIER = 3,      /* carrier cfg (fw_carrier_init) */
    FW_ERR_DEMOD = 4,        /* demodulator cfg (fw_demod_init) */
    FW_ERR_OBSERVER = 5,     /* observer cfg (fw_observer_init) */
    FW_ERR_VH = 6,           /* amplitude law cfg (fw_vh_law_init) */
    FW_ERR_CTRL = 7,         /* controller cfg (n_slow, ADC gain, voltage limit, SVPWM) */
    FW_ERR_ACTOR = 8,        /* policy actor without a model that passes fw_mlp_validate with
                                the state's scratch and has n_in 5 or 6, n_out 1 */
    FW_ERR_MLP_NULL = 9,     /* fw_mlp_validate: a required pointer is NULL */
    FW_ERR_MLP_SHAPE = 10,   /* layer sizes do not chain, zero width, or odd/short stride */
    FW_ERR_MLP_SHIFT = 11,   /* a requantization shift above 62 or an output shift not 1..62 */
    FW_ERR_MLP_RANGE = 12,   /* in_lo > in_hi, or out_max < 0 */
    FW_ERR_MLP_SCRATCH = 13, /* scratch_len below FW_MLP_SCRATCH_LEN(widest) */
    FW_ERR_MLP_TANH = 14,    /* tanh_frac_bits not 1..15, or tanh_len not matching it */
    FW_ERR_STARTUP = 15,     /* start-up (polarity detection) cfg (fw_startup_init) */
    FW_ERR_EMF = 16,         /* back-EMF observer cfg (fw_emf_init) */
    FW_ERR_HANDOVER = 17,    /* HFI/EMF handover cfg (fw_handover_init) */
    FW_ERR_LOCK = 18,        /* lock-loss detector cfg (fw_lockloss_init) */
    FW_ERR_SQDEMOD = 19,     /* square-wave demodulator cfg, or an injection not 0 or 1 */
    FW_ERR_FAULT = 20        /* fault supervisor cfg (fw_fault_init) */
} fw_status_t;
/* cffi-end */

#endif /* FW_TYPES_H */
