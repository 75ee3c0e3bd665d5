/*
 * ctrl_driver.c - runs fw_ctrl over a file of inputs (the sanitizer build's harness).
 * Usage: ctrl_driver IN.bin OUT.bin. IN: one fw_ctrl_cfg_t, then records of fw_ctrl_in_t
 * (native layout). OUT: the int32 fw_ctrl_init status, then per tick the fw_ctrl_state_t
 * after the tick followed by its fw_ctrl_out_t. Exit status 0 on success, 1 on bad usage or
 * I/O error, 2 if fw_ctrl_init rejects the cfg (the status is still written).
 * FW_MLP_MODEL (optional -D define) names the generated actor model (policy actor); without
 * it the actor is NULL.
 */
#include <stddef.h>
#include <stdio.h>

#include "fw_ctrl.h"

#ifdef FW_MLP_MODEL
extern const fw_mlp_model_t FW_MLP_MODEL;
#define DRIVER_ACTOR (&FW_MLP_MODEL)
#else
#define DRIVER_ACTOR NULL
#endif

int main(int argc, char **argv)
{
    fw_ctrl_cfg_t cfg;
    fw_ctrl_state_t st;
    fw_ctrl_in_t in;
    fw_ctrl_out_t out;
    int32_t status;
    FILE *fi;
    FILE *fo;
    int bad;
    if (argc != 3) {
        fprintf(stderr, "usage: %s IN.bin OUT.bin\n", argv[0]);
        return 1;
    }
    fi = fopen(argv[1], "rb");
    if ((fi == NULL) || (fread(&cfg, sizeof cfg, 1, fi) != 1)) {
        fprintf(stderr, "cannot read a cfg from %s\n", argv[1]);
        if (fi != NULL) {
            fclose(fi);
        }
        return 1;
    }
    fo = fopen(argv[2], "wb");
    if (fo == NULL) {
        fprintf(stderr, "cannot open %s\n", argv[2]);
        fclose(fi);
        return 1;
    }
    status = (int32_t)fw_ctrl_init(&st, &cfg, DRIVER_ACTOR);
    bad = fwrite(&status, sizeof status, 1, fo) != 1;
    while (!bad && status == (int32_t)FW_OK && fread(&in, sizeof in, 1, fi) == 1) {
        fw_ctrl_step(&st, &cfg, DRIVER_ACTOR, &in, &out);
        bad = (fwrite(&st, sizeof st, 1, fo) != 1) || (fwrite(&out, sizeof out, 1, fo) != 1);
    }
    bad = bad || ferror(fi);
    bad = (fclose(fo) != 0) || bad;
    fclose(fi);
    if (bad) {
        fprintf(stderr, "read or write error\n");
        return 1;
    }
    return (status == (int32_t)FW_OK) ? 0 : 2;
}
