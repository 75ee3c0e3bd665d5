/*
 * mlp_driver.c - runs a generated MLP over a file of inputs (the sanitizer build's harness).
 * Usage: mlp_driver IN.bin OUT.bin. IN: records of n_in int16 (native byte order); OUT: n_out
 * int32 per record. FW_MLP_MODEL (a -D define) names the const fw_mlp_model_t to run.
 * Exit status 0 on success, 1 on bad usage, I/O error or a model that fails validation.
 */
#include <stdio.h>

#include "fw_mlp.h"

#ifndef FW_MLP_MODEL
#error "define FW_MLP_MODEL to the generated model's name, e.g. -DFW_MLP_MODEL=actor_model"
#endif

extern const fw_mlp_model_t FW_MLP_MODEL;

#define MAX_WIDTH 1024

int main(int argc, char **argv)
{
    static int16_t scratch[FW_MLP_SCRATCH_LEN(MAX_WIDTH)];
    int16_t in[MAX_WIDTH];
    int32_t out[MAX_WIDTH];
    const fw_mlp_model_t *m = &FW_MLP_MODEL;
    if (argc != 3) {
        fprintf(stderr, "usage: %s IN.bin OUT.bin\n", argv[0]);
        return 1;
    }
    if ((m->widest > MAX_WIDTH) ||
        (fw_mlp_validate(m, (uint32_t)FW_MLP_SCRATCH_LEN(MAX_WIDTH)) != FW_OK)) {
        fprintf(stderr, "model fails fw_mlp_validate\n");
        return 1;
    }
    FILE *fi = fopen(argv[1], "rb");
    FILE *fo = fopen(argv[2], "wb");
    if ((fi == NULL) || (fo == NULL)) {
        fprintf(stderr, "cannot open %s or %s\n", argv[1], argv[2]);
        return 1;
    }
    while (fread(in, sizeof in[0], m->n_in, fi) == m->n_in) {
        fw_mlp_step(m, in, scratch, out);
        if (fwrite(out, sizeof out[0], m->n_out, fo) != m->n_out) {
            fprintf(stderr, "write error\n");
            return 1;
        }
    }
    int bad = ferror(fi) || (fclose(fo) != 0);
    fclose(fi);
    return bad ? 1 : 0;
}
