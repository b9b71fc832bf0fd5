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

    return failures == 0 ? 0 : 1;
}
