/* replay.c: a navigation host in C. Reads a mission log folder's sensor
 * streams, pushes their samples in time order through an auvnav navigator
 * handle, and writes the estimate at 10 Hz as `auvnav run` does:
 *
 *     replay LOG_DIR FILTER OUT.csv [PARTICLES]
 *
 * OUT.csv holds the rows of `auvnav run --log LOG_DIR --filter FILTER`'s
 * estimate.csv (default options; PARTICLES as `--particles`), the same
 * numbers printed with 17 significant digits. Build (from the repository
 * root, after `cargo build --release -p auvnav-c`):
 *
 *     cc -std=c99 -O2 -I bindings/c/include bindings/c/examples/replay.c \
 *        -L target/release -lauvnav_c -Wl,-rpath,"$PWD/target/release" -lm -o replay
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "auvnav.h"

#define MAX_COLS 8
#define OUTPUT_RATE_HZ 10.0

/* One stream of the log: its rows' values in the format's column order. */
typedef struct {
    const char *file;         /* e.g. "imu.csv" */
    const char *cols[MAX_COLS];
    size_t ncols;
    int rank;                 /* order of streams at equal times (measurements first) */
    double *v;                /* rows x ncols */
    size_t rows, next;
} Stream;

static int fail(const char *what) {
    fprintf(stderr, "replay: %s\n", what);
    return 1;
}

/* Split `line` at commas in place; returns the number of fields. */
static size_t split(char *line, char **fields, size_t max) {
    size_t n = 0;
    char *p = line;
    while (n < max) {
        fields[n++] = p;
        p = strchr(p, ',');
        if (!p) break;
        *p++ = '\0';
    }
    return n;
}

static void chomp(char *s) {
    size_t n = strlen(s);
    while (n > 0 && (s[n - 1] == '\n' || s[n - 1] == '\r')) s[--n] = '\0';
}

/* Read DIR/s->file (absent: an empty stream). The header may order the
 * columns freely and add others, as the library's reader allows. */
static int read_stream(const char *dir, Stream *s) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, s->file);
    FILE *f = fopen(path, "r");
    s->v = NULL;
    s->rows = s->next = 0;
    if (!f) return 0;
    char *line = NULL;
    size_t cap = 0, alloc = 0;
    char *fields[64];
    int index[MAX_COLS];
    if (getline(&line, &cap, f) < 0) {
        fprintf(stderr, "replay: %s: empty file\n", path);
        return 1;
    }
    chomp(line);
    size_t nh = split(line, fields, 64);
    for (size_t c = 0; c < s->ncols; c++) {
        index[c] = -1;
        for (size_t h = 0; h < nh; h++)
            if (strcmp(fields[h], s->cols[c]) == 0) index[c] = (int)h;
        if (index[c] < 0) {
            fprintf(stderr, "replay: %s: the header lacks column `%s`\n", path, s->cols[c]);
            return 1;
        }
    }
    for (size_t lineno = 2; getline(&line, &cap, f) >= 0; lineno++) {
        chomp(line);
        if (line[0] == '\0') continue;
        if (split(line, fields, 64) != nh) {
            fprintf(stderr, "replay: %s:%zu: expected %zu fields\n", path, lineno, nh);
            return 1;
        }
        if (s->rows == alloc) {
            alloc = alloc ? 2 * alloc : 1024;
            double *grown = realloc(s->v, alloc * s->ncols * sizeof *s->v);
            if (!grown) return fail("out of memory");
            s->v = grown;
        }
        for (size_t c = 0; c < s->ncols; c++) {
            char *end;
            double x = strtod(fields[index[c]], &end);
            if (end == fields[index[c]] || *end != '\0') {
                fprintf(stderr, "replay: %s:%zu:%d: not a number: `%s`\n", path, lineno,
                        index[c] + 1, fields[index[c]]);
                return 1;
            }
            s->v[s->rows * s->ncols + c] = x;
        }
        s->rows++;
    }
    free(line);
    fclose(f);
    return 0;
}

/* Push row `r` of stream `s` through the handle's push function for it. */
static AuvnavStatus push(AuvnavNavigator *nav, const Stream *s, const double *r) {
    if (strcmp(s->file, "imu.csv") == 0) {
        AuvnavImu x = {r[0], r[1], r[2], r[3], r[4], r[5], r[6]};
        return auvnav_push_imu(nav, &x);
    } else if (strcmp(s->file, "compass.csv") == 0) {
        AuvnavCompass x = {r[0], r[1], r[2], r[3], r[4], r[5]};
        return auvnav_push_compass(nav, &x);
    } else if (strcmp(s->file, "dvl.csv") == 0) {
        AuvnavDvl x = {r[0], r[1], r[2], r[3], r[4]};
        return auvnav_push_dvl(nav, &x);
    } else if (strcmp(s->file, "gps.csv") == 0) {
        AuvnavGps x = {r[0], (uint32_t)r[1], r[2], r[3], r[4], r[5]};
        return auvnav_push_gps(nav, &x);
    } else if (strcmp(s->file, "gps_fix.csv") == 0) {
        AuvnavGpsFix x = {r[0], r[1], r[2], r[3], r[4], r[5]};
        return auvnav_push_gps_fix(nav, &x);
    }
    AuvnavDepth x = {r[0], r[1]};
    return auvnav_push_depth(nav, &x);
}

static void write_row(FILE *out, const AuvnavEstimate *e) {
    const double v[17] = {e->t,  e->x,  e->y,  e->z,  e->qw, e->qx, e->qy, e->qz, e->u,
                          e->v,  e->w,  e->sx, e->sy, e->sz, e->su, e->sv, e->sw};
    for (int i = 0; i < 17; i++) fprintf(out, i ? ",%.17g" : "%.17g", v[i]);
    if (e->has_ess) fprintf(out, ",%.17g", e->ess);
    fputc('\n', out);
}

int main(int argc, char **argv) {
    if (argc < 4 || argc > 5) {
        fprintf(stderr, "usage: %s LOG_DIR FILTER OUT.csv [PARTICLES]\n", argv[0]);
        return 2;
    }
    Stream streams[] = {
        {"compass.csv", {"t", "roll", "pitch", "bx", "by", "bz"}, 6, 1, NULL, 0, 0},
        {"dvl.csv", {"t", "b1", "b2", "b3", "b4"}, 5, 2, NULL, 0, 0},
        {"gps.csv", {"t", "sat", "sx", "sy", "sz", "pr"}, 6, 3, NULL, 0, 0},
        {"gps_fix.csv", {"t", "x", "y", "z", "sigma_h", "sigma_v"}, 6, 4, NULL, 0, 0},
        {"depth.csv", {"t", "z"}, 2, 5, NULL, 0, 0},
        {"imu.csv", {"t", "ax", "ay", "az", "gx", "gy", "gz"}, 7, 9, NULL, 0, 0},
    };
    const size_t nstreams = sizeof streams / sizeof streams[0];
    for (size_t i = 0; i < nstreams; i++)
        if (read_stream(argv[1], &streams[i])) return 1;

    AuvnavOptions opts = auvnav_options_default();
    if (argc == 5) opts.particles = strtoull(argv[4], NULL, 10);
    AuvnavNavigator *nav = NULL;
    if (auvnav_navigator_from_log(argv[1], argv[2], &opts, &nav) != AUVNAV_STATUS_OK)
        return fail(auvnav_last_error());
    FILE *out = fopen(argv[3], "w");
    if (!out) return fail("cannot open the output file");

    /* The samples from the filter's start on, merged by time: at equal
     * times the measurements come before the IMU sample. */
    double t0, now, next_out;
    auvnav_time(nav, &t0);
    for (size_t i = 0; i < nstreams; i++)
        while (streams[i].next < streams[i].rows &&
               streams[i].v[streams[i].next * streams[i].ncols] < t0)
            streams[i].next++;
    const double period = 1.0 / OUTPUT_RATE_HZ;
    next_out = t0;
    int header = 0;
    unsigned long warned[4] = {0, 0, 0, 0};
    for (;;) {
        Stream *best = NULL;
        for (size_t i = 0; i < nstreams; i++) {
            Stream *s = &streams[i];
            if (s->next == s->rows) continue;
            double t = s->v[s->next * s->ncols];
            if (!best || t < best->v[best->next * best->ncols]) best = s;
        }
        if (!best) break;
        const double *row = &best->v[best->next * best->ncols];
        best->next++;
        AuvnavStatus st = push(nav, best, row);
        if (st < 0) return fail(auvnav_last_error());
        if (st > 0 && st < 4) warned[st]++;
        if (best->rank != 9) continue;
        auvnav_time(nav, &now);
        if (now >= next_out - 1e-9) {
            /* An estimate is due: read it at the first IMU sample at or
             * after the output instant. */
            AuvnavEstimate e;
            if (auvnav_estimate(nav, &e) != AUVNAV_STATUS_OK) return fail(auvnav_last_error());
            if (!header) {
                fputs("t,x,y,z,qw,qx,qy,qz,u,v,w,sx,sy,sz,su,sv,sw", out);
                fputs(e.has_ess ? ",ess\n" : "\n", out);
                header = 1;
            }
            write_row(out, &e);
            next_out += period * fmax(floor((now - next_out) / period + 1.0), 1.0);
        }
    }
    if (auvnav_flush(nav) != AUVNAV_STATUS_OK) return fail(auvnav_last_error());
    if (!header) fputs("t,x,y,z,qw,qx,qy,qz,u,v,w,sx,sy,sz,su,sv,sw\n", out);
    AuvnavStats stats;
    auvnav_stats(nav, &stats);
    fprintf(stderr,
            "replay: %s on %s: %llu samples pushed, %llu IMU steps, %llu updates; late applied "
            "%lu, late dropped %lu, non-finite %lu\n",
            argv[2], argv[1], (unsigned long long)stats.pushed,
            (unsigned long long)stats.imu_samples, (unsigned long long)stats.measurements,
            warned[AUVNAV_STATUS_LATE_APPLIED], warned[AUVNAV_STATUS_LATE_DROPPED],
            warned[AUVNAV_STATUS_NON_FINITE]);
    auvnav_navigator_free(nav);
    for (size_t i = 0; i < nstreams; i++) free(streams[i].v);
    return fclose(out) == 0 ? 0 : fail("writing the output file");
}
