/* Every error path of the C API returns a status and a message, never a crash:
 *
 *   errors TRUNCATED.plf DAMAGED.plf GOOD.plf
 *
 * Exits 0 when every call behaves as plf.h says, 1 (naming the call) otherwise. Run under
 * valgrind by bindings/c/test.sh: no leak, no invalid access.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plf.h"

static int failures = 0;

/* Expect `status` from a call that stored `err`; check and free the error. */
static void expect(const char *what, int status, plf_status want, plf_error *err, const char *needle) {
    if (status != (int)want) {
        fprintf(stderr, "FAIL %s: status %d, expected %d\n", what, status, (int)want);
        failures++;
    } else if (want != PLF_STATUS_OK) {
        const char *m = plf_error_message(err);
        if (!err || plf_error_status(err) != want || !m || (needle && !strstr(m, needle))) {
            fprintf(stderr, "FAIL %s: error %p message '%s' (wanted '%s')\n", what, (void *)err, m ? m : "(null)",
                    needle ? needle : "");
            failures++;
        } else {
            printf("ok %s: %s\n", what, m);
        }
    }
    plf_error_free(err);
}

/* Run `call` (which may store an error in `err`), then check its status and error. The
 * status is taken before `err` is read: C leaves the order of a call's arguments open. */
#define EXPECT(what, call, want, needle)                 \
    do {                                                 \
        plf_error *err = NULL;                           \
        int status_ = (call);                            \
        expect((what), status_, (want), err, (needle)); \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s TRUNCATED.plf DAMAGED.plf GOOD.plf\n", argv[0]);
        return 2;
    }
    plf_field *f = NULL;
    EXPECT("open a missing file", plf_field_open("/nonexistent/dir/x.plf", &f, &err), PLF_STATUS_IO, "x.plf");
    EXPECT("open a truncated file", plf_field_open(argv[1], &f, &err), PLF_STATUS_FORMAT, argv[1]);
    EXPECT("open a damaged file", plf_field_open(argv[2], &f, &err), PLF_STATUS_FORMAT, argv[2]);
    EXPECT("open a null path", plf_field_open(NULL, &f, &err), PLF_STATUS_NULL_ARGUMENT, "null");
    EXPECT("open into a null field", plf_field_open(argv[3], NULL, &err), PLF_STATUS_NULL_ARGUMENT, "null");
    /* A null err is allowed: the status alone. */
    if (plf_field_open("/nonexistent/x.plf", &f, NULL) != PLF_STATUS_IO || f != NULL) {
        fprintf(stderr, "FAIL open with a null err\n");
        failures++;
    }
    EXPECT("open a good file", plf_field_open(argv[3], &f, &err), PLF_STATUS_OK, NULL);
    if (!f) return 1;

    size_t n = plf_field_point_count(f);
    float eye[3] = {4.0f, 1.0f, 2.0f};
    float one[3];
    static float rgb[3 * 200000];
    if (3 * n > sizeof rgb / sizeof rgb[0]) return 1;
    EXPECT("reconstruct into a short buffer", plf_reconstruct_all(f, eye, rgb, 3 * n - 1, 0, &err), PLF_STATUS_INVALID_ARGUMENT, "out_len");
    EXPECT("reconstruct with a null eye", plf_reconstruct_all(f, NULL, rgb, 3 * n, 0, &err), PLF_STATUS_NULL_ARGUMENT, "null");
    EXPECT("reconstruct a null field", plf_reconstruct_all(NULL, eye, rgb, 3 * n, 0, &err), PLF_STATUS_NULL_ARGUMENT, "null");
    float nan_eye[3] = {NAN, 0.0f, 1.0f};
    EXPECT("reconstruct for a NaN eye", plf_reconstruct_all(f, nan_eye, rgb, 3 * n, 1, &err), PLF_STATUS_INVALID_ARGUMENT, "eye");
    uint32_t past[1] = {(uint32_t)n};
    EXPECT("reconstruct an index past the end", plf_reconstruct_indices(f, eye, past, 1, one, 3, &err), PLF_STATUS_INVALID_ARGUMENT, NULL);
    EXPECT("reconstruct null indices", plf_reconstruct_indices(f, eye, NULL, 1, one, 3, &err), PLF_STATUS_NULL_ARGUMENT, "indices");
    EXPECT("reconstruct on three threads", plf_reconstruct_all(f, eye, rgb, 3 * n, 3, &err), PLF_STATUS_OK, NULL);
    uint32_t last[1] = {(uint32_t)(n - 1)};
    EXPECT("reconstruct one index", plf_reconstruct_indices(f, eye, last, 1, one, 3, &err), PLF_STATUS_OK, NULL);
    if (memcmp(one, rgb + 3 * (n - 1), sizeof one) != 0) {
        fprintf(stderr, "FAIL the indexed colour differs from the batch one\n");
        failures++;
    }
    plf_field_free(f);
    plf_field_free(NULL);
    plf_error_free(NULL);
    if (plf_field_point_count(NULL) != 0 || plf_field_positions(NULL) || plf_field_kind(NULL) ||
        plf_field_is_linear(NULL) != -1 || strcmp(plf_error_message(NULL), "") != 0) {
        fprintf(stderr, "FAIL the null-field accessors\n");
        failures++;
    }
    printf("%s: %d failures\n", argv[0], failures);
    return failures ? 1 : 0;
}
