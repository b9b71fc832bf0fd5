/*
 * nh3d C example: evaluate the generated feedback law through the C ABI of
 * crates/ffi at a few fixed states, plus error cases, and print every number
 * with %.17g (round-trips doubles exactly).
 *
 * Build (from the workspace root, after `cargo build -p nh3d-ffi --release`):
 *
 *   cc -std=c99 -Wall -Wextra -Werror -Icrates/ffi/include \
 *      examples/c/nh3d_example.c target/release/libnh3d_ffi.a \
 *      -lm -lpthread -ldl -o nh3d_example
 *
 * crates/ffi/tests/c_example.rs compiles and runs it and checks every line
 * against the Rust law. Output lines (space separated):
 *
 *   version <v>
 *   law <rho> <delta> <gamma> <zeta> <theta> <status> <name> [<v> <q> <r_tilde> <r>]
 *   lyapunov <rho> <delta> <gamma> <zeta> <theta> <status> <name> [<V>]
 *   decay <rho> <delta> <gamma> <zeta> <theta> <status> <name> [<W>]
 *   c2s <x> <y> <z> <psi> <theta> <status> <name> [<rho> <delta> <gamma> <zeta> <theta>]
 *   pitched_target <status> <name>
 *   null <function> <status> <name>
 *   untouched <function> <0|1>
 *
 * The numbers in brackets are printed only when the status is NH3D_OK.
 * Exit status 0 unless a check in this file itself fails.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "nh3d.h"

static void print_state(const char *what, const Nh3dSpherical *s) {
    printf("%s %.17g %.17g %.17g %.17g %.17g", what, s->rho, s->delta, s->gamma,
           s->zeta, s->theta);
}

static void print_status(Nh3dStatus status) {
    printf(" %d %s", (int)status, nh3d_status_name(status));
}

int main(void) {
    int failures = 0;
    const Nh3dGains gains = nh3d_gains_paper();
    const Nh3dSpherical states[] = {
        {1.0, 0.3, -0.2, 0.4, 0.1},
        {5.0, -2.5, 1.2, -0.9, 0.7},
        {0.25, 3.0, -3.0, 1.3, -1.1},
        {0.0, 0.5, 0.5, 0.2, -0.3}, /* rho = 0: the law is continuous there */
        {12.5, 1.0e-9, -1.0e-9, 1.0e-6, 2.0},
        {1.0, 0.3, -0.2, 2.0, 0.1},  /* zeta = 2 > pi/2: outside D */
        {-1.0, 0.3, -0.2, 0.4, 0.1}, /* negative range */
    };
    const size_t n = sizeof states / sizeof states[0];
    size_t i;

    printf("version %s\n", nh3d_version());

    for (i = 0; i < n; i++) {
        Nh3dInputs u;
        double v;
        Nh3dStatus status = nh3d_law(&states[i], &gains, &u);
        print_state("law", &states[i]);
        print_status(status);
        if (status == NH3D_OK) {
            printf(" %.17g %.17g %.17g %.17g", u.v, u.q, u.r_tilde, u.r);
        }
        printf("\n");

        status = nh3d_lyapunov(&states[i], &gains, &v);
        print_state("lyapunov", &states[i]);
        print_status(status);
        if (status == NH3D_OK) {
            printf(" %.17g", v);
        }
        printf("\n");

        status = nh3d_decay(&states[i], &gains, &v);
        print_state("decay", &states[i]);
        print_status(status);
        if (status == NH3D_OK) {
            printf(" %.17g", v);
        }
        printf("\n");
    }

    /* Cartesian -> spherical, a regular pose and one on the singular axis. */
    {
        const Nh3dTarget target = {0.0, 0.0, 0.0, 0.0, 0.0};
        const Nh3dCartesian poses[] = {
            {3.0, -4.0, 1.5, 0.7, -0.2},
            {0.0, 0.0, 2.0, 0.0, 0.0}, /* straight above the target */
        };
        size_t j;
        for (j = 0; j < sizeof poses / sizeof poses[0]; j++) {
            Nh3dSpherical s;
            Nh3dStatus status = nh3d_cartesian_to_spherical(&poses[j], &target, &s);
            printf("c2s %.17g %.17g %.17g %.17g %.17g", poses[j].x, poses[j].y,
                   poses[j].z, poses[j].psi, poses[j].theta);
            print_status(status);
            if (status == NH3D_OK) {
                printf(" %.17g %.17g %.17g %.17g %.17g", s.rho, s.delta, s.gamma,
                       s.zeta, s.theta);
            }
            printf("\n");
        }
    }

    /* A target with non-zero pitch: Theorem 1 does not cover it (finding F1),
     * so the map refuses it with its own status. */
    {
        const Nh3dTarget pitched = {0.0, 0.0, 0.0, 0.0, 0.3};
        const Nh3dCartesian pose = {3.0, -4.0, 1.5, 0.7, -0.2};
        Nh3dSpherical s;
        Nh3dStatus status = nh3d_cartesian_to_spherical(&pose, &pitched, &s);
        printf("pitched_target");
        print_status(status);
        printf("\n");
        if (status != NH3D_PITCHED_TARGET) {
            failures++;
        }
    }

    /* The single-precision law, for flight computers with an f32 FPU only:
     * the same states in float, plus one near the singular set (tan zeta
     * about 900), outside the f32 accuracy region (its own status code). */
    {
        const Nh3dGainsF32 gains32 = {0.6f, 0.5f, 0.25f, 1.0f, 0.5f};
        for (i = 0; i <= n; i++) {
            Nh3dSphericalF32 s32;
            Nh3dInputsF32 u32;
            Nh3dStatus status;
            if (i < n) {
                s32.rho = (float)states[i].rho;
                s32.delta = (float)states[i].delta;
                s32.gamma = (float)states[i].gamma;
                s32.zeta = (float)states[i].zeta;
                s32.theta = (float)states[i].theta;
            } else {
                s32.rho = 1.0f;
                s32.delta = 0.3f;
                s32.gamma = -0.2f;
                s32.zeta = 1.5697f;
                s32.theta = 0.1f;
            }
            status = nh3d_law_f32(&s32, &gains32, &u32);
            printf("law_f32 %.9g %.9g %.9g %.9g %.9g", s32.rho, s32.delta,
                   s32.gamma, s32.zeta, s32.theta);
            print_status(status);
            if (status == NH3D_OK) {
                printf(" %.9g %.9g %.9g %.9g", u32.v, u32.q, u32.r_tilde, u32.r);
            }
            printf("\n");
            if (i == n && status != NH3D_OUTSIDE_F32_REGION) {
                failures++;
            }
        }
    }

    /* NULL pointers are a status, not a crash. */
    {
        Nh3dInputs u;
        printf("null law_state");
        print_status(nh3d_law(NULL, &gains, &u));
        printf("\nnull law_gains");
        print_status(nh3d_law(&states[0], NULL, &u));
        printf("\nnull law_out");
        print_status(nh3d_law(&states[0], &gains, NULL));
        printf("\nnull lyapunov_out");
        print_status(nh3d_lyapunov(&states[0], &gains, NULL));
        printf("\nnull check_gains");
        print_status(nh3d_check_gains(NULL));
        printf("\n");
    }

    /* On error nothing is written through the output pointer. */
    {
        Nh3dInputs u, before;
        memset(&u, 0xA5, sizeof u);
        before = u;
        if (nh3d_law(&states[5], &gains, &u) != NH3D_OUTSIDE_DOMAIN) {
            failures++;
        }
        printf("untouched law %d\n", memcmp(&u, &before, sizeof u) == 0);
        if (memcmp(&u, &before, sizeof u) != 0) {
            failures++;
        }
    }

    /* An invalid gain. */
    {
        Nh3dGains bad = gains;
        Nh3dInputs u;
        bad.k3 = 0.0;
        printf("bad_gain");
        print_status(nh3d_law(&states[0], &bad, &u));
        printf("\n");
    }

    /* The bounded law in a sampled closed loop: start 0.1 m off the vertical
     * at 1 m height (tan zeta0 = 10), the certified configuration at 1 kHz
     * (input held over each period, RK4 with 4 substeps of the open-loop
     * kinematics), 30 s. Prints the peak |v|, |q|, |r| (inside the box) and
     * the final V. */
    {
        const Nh3dCartesian start = {0.1, 0.0, 1.0, 0.0, 0.0};
        const Nh3dTarget target = {0.0, 0.0, 0.0, 0.0, 0.0};
        const Nh3dBounds box = {0.0, 1.0, 1.0, 1.0, 1.0, 1};
        const Nh3dFilterConfig cfg = {0.1, 0.5, 1.0, 1.0, 1.0, 100.0,
                                      0.5, 10.0, 1e-3};
        const double period = 1e-3;
        const int samples = 30000, substeps = 4;
        Nh3dFilterContext ctx = {0};
        Nh3dSpherical s;
        double peak_v = 0.0, peak_q = 0.0, peak_r = 0.0, v_first = 0.0, v_last = 0.0;
        long qp = 0, scaled = 0, solves = 0;
        int k, ok = 1;
        if (nh3d_cartesian_to_spherical(&start, &target, &s) != NH3D_OK) {
            failures++;
            ok = 0;
        }
        for (k = 0; ok && k < samples; k++) {
            Nh3dBoundedOutput o;
            Nh3dHeldInputs u;
            int j;
            if (nh3d_saturated_law(&s, &gains, &box, &cfg, &ctx, &o) != NH3D_OK) {
                ok = 0;
                break;
            }
            if (k == 0) {
                v_first = o.lyapunov;
            }
            v_last = o.lyapunov;
            peak_v = fabs(o.v) > peak_v ? fabs(o.v) : peak_v;
            peak_q = fabs(o.q) > peak_q ? fabs(o.q) : peak_q;
            peak_r = fabs(o.r) > peak_r ? fabs(o.r) : peak_r;
            qp += o.instant_path == NH3D_PATH_QP;
            scaled += o.path == NH3D_PATH_HOLD_SCALED;
            solves += o.kkt_solves;
            u.v = o.v;
            u.q = o.q;
            u.r_tilde = o.r_tilde;
            for (j = 0; ok && j < substeps; j++) {
                const double h = period / substeps;
                Nh3dField k1, k2, k3, k4;
                Nh3dSpherical y;
                ok = nh3d_open_loop_field(&s, &u, &k1) == NH3D_OK;
                y = s;
                y.rho += 0.5 * h * k1.rho_dot; y.delta += 0.5 * h * k1.delta_dot;
                y.gamma += 0.5 * h * k1.gamma_dot; y.zeta += 0.5 * h * k1.zeta_dot;
                y.theta += 0.5 * h * k1.theta_dot;
                ok = ok && nh3d_open_loop_field(&y, &u, &k2) == NH3D_OK;
                y = s;
                y.rho += 0.5 * h * k2.rho_dot; y.delta += 0.5 * h * k2.delta_dot;
                y.gamma += 0.5 * h * k2.gamma_dot; y.zeta += 0.5 * h * k2.zeta_dot;
                y.theta += 0.5 * h * k2.theta_dot;
                ok = ok && nh3d_open_loop_field(&y, &u, &k3) == NH3D_OK;
                y = s;
                y.rho += h * k3.rho_dot; y.delta += h * k3.delta_dot;
                y.gamma += h * k3.gamma_dot; y.zeta += h * k3.zeta_dot;
                y.theta += h * k3.theta_dot;
                ok = ok && nh3d_open_loop_field(&y, &u, &k4) == NH3D_OK;
                if (ok) {
                    s.rho += h / 6.0 * (k1.rho_dot + 2.0 * k2.rho_dot + 2.0 * k3.rho_dot + k4.rho_dot);
                    s.delta += h / 6.0 * (k1.delta_dot + 2.0 * k2.delta_dot + 2.0 * k3.delta_dot + k4.delta_dot);
                    s.gamma += h / 6.0 * (k1.gamma_dot + 2.0 * k2.gamma_dot + 2.0 * k3.gamma_dot + k4.gamma_dot);
                    s.zeta += h / 6.0 * (k1.zeta_dot + 2.0 * k2.zeta_dot + 2.0 * k3.zeta_dot + k4.zeta_dot);
                    s.theta += h / 6.0 * (k1.theta_dot + 2.0 * k2.theta_dot + 2.0 * k3.theta_dot + k4.theta_dot);
                }
            }
        }
        if (!ok) {
            failures++;
        }
        printf("bounded %d %d %.17g %.17g %.17g %.17g %.17g %ld %ld %ld\n", ok, k,
               peak_v, peak_q, peak_r, v_first, v_last, qp, scaled, solves);
    }

    /* The bounded law's typed errors; nothing written on error. */
    {
        Nh3dBounds bad_box = {0.5, 1.0, 1.0, 1.0, 0.0, 0}; /* v_min > 0 */
        Nh3dFilterConfig bad_cfg = {0.1, 1.5, 1.0, 1.0, 1.0, 100.0, 0.0, 0.0, 0.0};
        const Nh3dBounds box = {0.0, 1.0, 1.0, 1.0, 0.0, 0};
        const Nh3dFilterConfig cfg = {0.1, 0.5, 1.0, 1.0, 1.0, 100.0, 0.0, 0.0, 0.0};
        Nh3dFilterContext ctx = {0}, ctx_before;
        Nh3dBoundedOutput o, before;
        Nh3dSpherical nan_state = states[0];
        memset(&o, 0xA5, sizeof o);
        before = o;
        ctx_before = ctx;
        nan_state.theta = NAN;
        printf("bounded_bad_bounds");
        print_status(nh3d_saturated_law(&states[0], &gains, &bad_box, &cfg, &ctx, &o));
        printf("\nbounded_bad_config");
        print_status(nh3d_saturated_law(&states[0], &gains, &box, &bad_cfg, &ctx, &o));
        printf("\nbounded_nan_state");
        print_status(nh3d_saturated_law(&nan_state, &gains, &box, &cfg, &ctx, &o));
        printf("\nbounded_null");
        print_status(nh3d_saturated_law(&states[0], &gains, &box, &cfg, NULL, &o));
        printf("\n");
        printf("bounded_untouched %d\n", memcmp(&o, &before, sizeof o) == 0 &&
                                             memcmp(&ctx, &ctx_before, sizeof ctx) == 0);
        if (memcmp(&o, &before, sizeof o) != 0) {
            failures++;
        }
    }

    return failures == 0 ? 0 : 1;
}
