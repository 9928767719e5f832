/* Open a .plf file, reconstruct every point's colour for one eye, write them as raw float32.
 *
 *   reconstruct FIELD.plf X Y Z OUT.f32 [THREADS]
 *
 * Build (from the repository's top level, after cargo build --release -p plf-capi):
 *   cc -std=c99 -Wall -Wextra -Ibindings/c/include bindings/c/examples/reconstruct.c \
 *      target/release/libplf_capi.a -lpthread -ldl -lm -o reconstruct
 */
#include <stdio.h>
#include <stdlib.h>

#include "plf.h"

static int fail(plf_error *err) {
    fprintf(stderr, "error %d: %s\n", (int)plf_error_status(err), plf_error_message(err));
    plf_error_free(err);
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s FIELD.plf X Y Z OUT.f32 [THREADS]\n", argv[0]);
        return 2;
    }
    const float eye[3] = {strtof(argv[2], NULL), strtof(argv[3], NULL), strtof(argv[4], NULL)};
    size_t threads = argc > 6 ? (size_t)strtoul(argv[6], NULL, 10) : 0;

    plf_field *field = NULL;
    plf_error *err = NULL;
    if (plf_field_open(argv[1], &field, &err) != PLF_STATUS_OK) return fail(err);

    size_t n = plf_field_point_count(field);
    float *rgb = malloc(3 * n * sizeof(float) + 1);
    if (!rgb) {
        plf_field_free(field);
        return 1;
    }
    if (plf_reconstruct_all(field, eye, rgb, 3 * n, threads, &err) != PLF_STATUS_OK) {
        free(rgb);
        plf_field_free(field);
        return fail(err);
    }
    const float *p = plf_field_positions(field);
    printf("%s field, %zu points, %s values; point 0 at (%g, %g, %g) has colour (%g, %g, %g)\n",
           plf_field_kind(field), n, plf_field_is_linear(field) ? "linear" : "display", p[0], p[1],
           p[2], rgb[0], rgb[1], rgb[2]);

    FILE *out = fopen(argv[5], "wb");
    int ok = out && fwrite(rgb, sizeof(float), 3 * n, out) == 3 * n;
    if (out) ok = (fclose(out) == 0) && ok;
    free(rgb);
    plf_field_free(field);
    if (!ok) {
        fprintf(stderr, "cannot write %s\n", argv[5]);
        return 1;
    }
    return 0;
}
