/* bad_input.c: the C ABI against bad input, run by tests/c_programs.rs:
 *
 *     bad_input LOG_DIR
 *
 * NULL pointers, unknown names, a missing folder, NaN and infinite samples,
 * samples out of order, a buffer too small, a malformed mission.toml: each
 * gives its status code and a message, never a crash; the handle keeps
 * working. Exits 0 when every check holds, else 1 naming the failed check.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "auvnav.h"

static int failures = 0;

#define CHECK(cond)                                                                       \
    do {                                                                                  \
        if (!(cond)) {                                                                    \
            fprintf(stderr, "bad_input.c:%d: check failed: %s (last error: %s)\n",        \
                    __LINE__, #cond, auvnav_last_error());                                \
            failures++;                                                                   \
        }                                                                                 \
    } while (0)

#define STATUS(call, want)                                                                \
    do {                                                                                  \
        AuvnavStatus got_ = (call);                                                       \
        if (got_ != (want)) {                                                             \
            fprintf(stderr, "bad_input.c:%d: %s gave %s, expected %s (last error: %s)\n", \
                    __LINE__, #call, auvnav_status_name(got_), auvnav_status_name(want),  \
                    auvnav_last_error());                                                 \
            failures++;                                                                   \
        }                                                                                 \
    } while (0)

static int mentions(const char *what) { return strstr(auvnav_last_error(), what) != NULL; }

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *text = malloc((size_t)n + 1);
    if (text && fread(text, 1, (size_t)n, f) != (size_t)n) n = 0;
    if (text) text[n] = '\0';
    fclose(f);
    return text;
}

static int finite_estimate(const AuvnavEstimate *e) {
    return isfinite(e->x) && isfinite(e->y) && isfinite(e->z) && isfinite(e->qw) &&
           isfinite(e->u) && isfinite(e->sx);
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s LOG_DIR\n", argv[0]);
        return 2;
    }
    const char *log_dir = argv[1];
    AuvnavNavigator *nav = NULL;

    /* Creation: NULL pointers, unknown names, a missing folder. */
    STATUS(auvnav_navigator_from_log(NULL, "eskf", NULL, &nav), AUVNAV_STATUS_ERR_NULL);
    CHECK(mentions("log_dir"));
    STATUS(auvnav_navigator_from_log(log_dir, "eskf", NULL, NULL), AUVNAV_STATUS_ERR_NULL);
    STATUS(auvnav_navigator_from_log(log_dir, "kalman", NULL, &nav), AUVNAV_STATUS_ERR_ARGUMENT);
    CHECK(mentions("expected one of ekf, ukf"));
    AuvnavOptions opts = auvnav_options_default();
    opts.backend = "fast";
    STATUS(auvnav_navigator_from_log(log_dir, "ekf", &opts, &nav), AUVNAV_STATUS_ERR_ARGUMENT);
    CHECK(mentions("backend"));
    STATUS(auvnav_navigator_from_log("/nonexistent/log", "ekf", NULL, &nav), AUVNAV_STATUS_ERR_IO);
    CHECK(mentions("mission.toml"));
    CHECK(nav == NULL);

    STATUS(auvnav_navigator_from_log(log_dir, "eskf", NULL, &nav), AUVNAV_STATUS_OK);
    if (!nav) return 1;
    double t0 = NAN, t = NAN;
    STATUS(auvnav_time(nav, &t0), AUVNAV_STATUS_OK);
    STATUS(auvnav_time(nav, NULL), AUVNAV_STATUS_ERR_NULL);

    /* Good samples, then NaN, infinite and out-of-order ones. */
    AuvnavImu imu1 = {t0 + 0.01, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0};
    AuvnavImu imu2 = {t0 + 0.02, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0};
    AuvnavImu imu_nan = {t0 + 0.03, NAN, 0.0, -9.81, 0.0, 0.0, 0.0};
    AuvnavImu imu_back = {t0 + 0.005, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0};
    AuvnavDvl dvl_inf = {t0 + 0.03, 0.1, 0.1, 0.1, INFINITY};
    AuvnavGps gps_nan = {t0 + 0.03, 7, 1.0e7, 2.0e7, -2.0e7, NAN};
    AuvnavDepth depth_late = {t0 + 0.01, 0.2};
    AuvnavDepth depth_stale = {t0 - 5.0, 0.2};
    STATUS(auvnav_push_imu(nav, &imu1), AUVNAV_STATUS_OK);
    STATUS(auvnav_push_imu(nav, &imu2), AUVNAV_STATUS_OK);
    STATUS(auvnav_push_imu(nav, &imu_nan), AUVNAV_STATUS_NON_FINITE);
    CHECK(mentions("NaN"));
    STATUS(auvnav_push_dvl(nav, &dvl_inf), AUVNAV_STATUS_NON_FINITE);
    STATUS(auvnav_push_gps(nav, &gps_nan), AUVNAV_STATUS_NON_FINITE);
    STATUS(auvnav_push_imu(nav, &imu_back), AUVNAV_STATUS_LATE_DROPPED);
    CHECK(mentions("older than the filter's time"));
    STATUS(auvnav_push_depth(nav, &depth_late), AUVNAV_STATUS_LATE_APPLIED);
    STATUS(auvnav_push_depth(nav, &depth_stale), AUVNAV_STATUS_LATE_DROPPED);
    /* A far-future timestamp: refused (nothing sized from it), counted. */
    AuvnavImu imu_far = {1.0e15, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0};
    STATUS(auvnav_push_imu(nav, &imu_far), AUVNAV_STATUS_ERR_ARGUMENT);
    CHECK(mentions("max_ahead_s"));
    STATUS(auvnav_push_imu(nav, NULL), AUVNAV_STATUS_ERR_NULL);
    STATUS(auvnav_push_imu(NULL, &imu1), AUVNAV_STATUS_ERR_NULL);

    AuvnavStats st;
    STATUS(auvnav_stats(nav, &st), AUVNAV_STATUS_OK);
    CHECK(st.pushed == 9 && st.nonfinite == 3 && st.late_dropped == 2 && st.late_applied == 1);
    CHECK(st.too_far_ahead == 1);
    CHECK(st.imu_samples == 2);
    STATUS(auvnav_time(nav, &t), AUVNAV_STATUS_OK);
    CHECK(fabs(t - (t0 + 0.02)) < 1e-12);
    AuvnavEstimate e, e2;
    STATUS(auvnav_estimate(nav, &e), AUVNAV_STATUS_OK);
    CHECK(finite_estimate(&e) && !e.has_ess && e.has_cov_nav);
    CHECK(fabs(e.sx * e.sx - e.cov_pos[0]) <= 1e-12 * e.cov_pos[0]);
    CHECK(e.cov_nav[3 * 9 + 3] == e.cov_pos[0]); /* [dv, dp, dtheta]: dp starts at 3 */

    /* Snapshot: a buffer too small, then one that fits; the restored handle
     * goes on with the same estimates. */
    size_t len = 0;
    char tiny[8];
    STATUS(auvnav_snapshot(nav, tiny, sizeof tiny, &len), AUVNAV_STATUS_ERR_BUFFER_TOO_SMALL);
    CHECK(len > sizeof tiny);
    STATUS(auvnav_snapshot(nav, NULL, 0, &len), AUVNAV_STATUS_ERR_BUFFER_TOO_SMALL);
    char *snap = malloc(len + 1);
    STATUS(auvnav_snapshot(nav, snap, len + 1, &len), AUVNAV_STATUS_OK);
    CHECK(strlen(snap) == len);
    AuvnavNavigator *twin = NULL;
    STATUS(auvnav_restore(snap, &twin), AUVNAV_STATUS_OK);
    STATUS(auvnav_restore("{\"kind\":\"host\"", &twin), AUVNAV_STATUS_ERR_ARGUMENT);
    STATUS(auvnav_restore(NULL, &twin), AUVNAV_STATUS_ERR_NULL);
    AuvnavImu imu3 = {t0 + 0.03, 0.01, 0.0, -9.8, 0.001, 0.0, 0.0};
    STATUS(auvnav_push_imu(nav, &imu3), AUVNAV_STATUS_OK);
    STATUS(auvnav_push_imu(twin, &imu3), AUVNAV_STATUS_OK);
    STATUS(auvnav_estimate(nav, &e), AUVNAV_STATUS_OK);
    STATUS(auvnav_estimate(twin, &e2), AUVNAV_STATUS_OK);
    CHECK(memcmp(&e.x, &e2.x, sizeof(double)) == 0 && e.u == e2.u && e.sx == e2.sx && e.t == e2.t);
    free(snap);

    /* From mission.toml text and an initial state (the estimate). */
    char path[4096];
    snprintf(path, sizeof path, "%s/mission.toml", log_dir);
    char *mission = read_file(path);
    CHECK(mission != NULL);
    AuvnavInitialState init = {e.t, e.x, e.y, e.z, e.qw, e.qx, e.qy, e.qz, e.u, e.v, e.w, {0}, true};
    memcpy(init.cov, e.cov_nav, sizeof init.cov);
    AuvnavNavigator *fresh = NULL;
    STATUS(auvnav_navigator_new("ukf", mission, &init, NULL, &fresh), AUVNAV_STATUS_OK);
    AuvnavImu imu4 = {t0 + 0.04, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0};
    STATUS(auvnav_push_imu(fresh, &imu4), AUVNAV_STATUS_OK);
    STATUS(auvnav_estimate(fresh, &e2), AUVNAV_STATUS_OK);
    CHECK(finite_estimate(&e2) && fabs(e2.t - (t0 + 0.04)) < 1e-12);
    AuvnavNavigator *bad = NULL;
    STATUS(auvnav_navigator_new("ukf", "[imu]\nrate_hz = 'fast'\n", &init, NULL, &bad),
           AUVNAV_STATUS_ERR_ARGUMENT);
    CHECK(mentions("mission.toml"));
    init.qw = init.qx = init.qy = init.qz = 0.0;
    STATUS(auvnav_navigator_new("ukf", mission, &init, NULL, &bad), AUVNAV_STATUS_ERR_ARGUMENT);
    CHECK(mentions("quaternion"));
    init.qw = 1.0;
    init.x = NAN;
    STATUS(auvnav_navigator_new("ukf", mission, &init, NULL, &bad), AUVNAV_STATUS_ERR_ARGUMENT);
    CHECK(bad == NULL);
    free(mission);

    CHECK(strcmp(auvnav_status_name(AUVNAV_STATUS_NON_FINITE), "AUVNAV_STATUS_NON_FINITE") == 0);
    CHECK(strcmp(auvnav_status_name(99), "AUVNAV_STATUS_UNKNOWN") == 0);
    auvnav_navigator_free(fresh);
    auvnav_navigator_free(twin);
    auvnav_navigator_free(nav);
    auvnav_navigator_free(NULL);
    if (failures == 0) printf("bad_input: all checks passed\n");
    return failures == 0 ? 0 : 1;
}
