/* The archive's /robot messages, a chunk's at once (bench/record/foxglove.py Scene.records):
 * per row drawn, the robot's varying values as Scene._values computes them (the same operations
 * in the same order, built with -ffp-contract=off: the same bits), written into the robot
 * entity's template, framed as foxglove.SceneUpdate and then as an MCAP Message record
 * (bench/record/mcap_writer.py: opcode, length, channel, sequence, log time, publish time).
 *
 * The Python side keeps Scene.draw (numpy) as the reference: tests/test_record_foxglove.py checks
 * both give the same bytes, and the generated classes parse them to the same message. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "brp_framing.h"

#define SCENE_VALUES 34  /* bench.record.foxglove.N_VALUES */
#define SCENE_COLUMNS 10 /* bench.record.foxglove.SCENE_COLUMNS */
#define MCAP_MESSAGE 0x05
#define MCAP_HEADER 31 /* opcode 1, length 8, channel 2, sequence 4, log time 8, publish time 8 */

/* Laid out as bench/record/foxglove.py's _SceneC. */
typedef struct {
    const uint8_t *head; /* the static entity's field and the robot entity's tag */
    const uint8_t *tmpl; /* the robot entity without its timestamp; a slot per value */
    const int64_t *slot; /* SCENE_VALUES offsets into tmpl, in value order */
    int64_t head_len, tmpl_len;
    double jaw_a[2];      /* A's jaw centre from its joint */
    double side_t[2][2];  /* each finger's side of the jaw centre, along the line */
    double end_hn[2][2];  /* each end of a finger, across the line */
    double jaw_opening, closed_at;
    double palette[3][3]; /* open, closed, holding (r, g, b in 0..1) */
} scene_t;

size_t scene_sizeof(void) { return sizeof(scene_t); }

/* numpy's maximum / minimum: a NaN wins */
static double np_max(double a, double b) { return (a >= b || a != a) ? a : b; }
static double np_min(double a, double b) { return (a <= b || a != a) ? a : b; }

static void put_u64(uint8_t *at, uint64_t v) {
    brp_put_u32(at, (uint32_t)v);
    brp_put_u32(at + 4, (uint32_t)(v >> 32));
}

static size_t varint(uint8_t *at, uint64_t v) {
    size_t n = 0;
    while (v >= 0x80) {
        at[n++] = (uint8_t)((v & 0x7F) | 0x80);
        v >>= 7;
    }
    at[n++] = (uint8_t)v;
    return n;
}

/* Scene._values of one row c (SCENE_COLUMNS) into v (SCENE_VALUES). */
static void values(const scene_t *s, const double *c, double *v) {
    for (int i = 0; i < 6; i++) v[i] = v[6 + i] = c[i]; /* the links' points, the joints */
    const double centre[2][2] = {{c[0] + s->jaw_a[0], c[1] + s->jaw_a[1]}, {c[4], c[5]}};
    for (int g = 0; g < 2; g++) {
        double pos = c[6 + 2 * g], holding = c[7 + 2 * g];
        double half_gap = s->jaw_opening * (1.0 - np_min(np_max(pos, 0.0), 1.0)) / 2;
        for (int side = 0; side < 2; side++)
            for (int end = 0; end < 2; end++)
                for (int xy = 0; xy < 2; xy++) {
                    double base = centre[g][xy] + half_gap * s->side_t[side][xy];
                    v[12 + ((g * 2 + side) * 2 + end) * 2 + xy] = base + s->end_hn[end][xy];
                }
        int state = holding > 0.5 ? 2 : (pos >= s->closed_at ? 1 : 0);
        for (int k = 0; k < 3; k++) v[28 + 3 * g + k] = s->palette[state][k];
    }
}

/* n rows c (n x SCENE_COLUMNS), each one's entity timestamp stamp (bench ns, >= 0) and log time,
 * as Message records on `channel` from sequence seq0, end to end into out (cap bytes); each
 * record's offset in off. Returns the bytes written, or -1 when cap is too small. */
int64_t scene_records(const scene_t *s, const double *c, const int64_t *stamp, const int64_t *log,
                      int64_t n, int64_t channel, int64_t seq0, uint8_t *out, int64_t cap,
                      int64_t *off) {
    size_t at = 0, tmpl = (size_t)s->tmpl_len, head = (size_t)s->head_len;
    for (int64_t i = 0; i < n; i++) {
        uint8_t ts[24];
        size_t ts_len = 0;
        uint64_t sec = (uint64_t)stamp[i] / 1000000000u, nanos = (uint64_t)stamp[i] % 1000000000u;
        if (sec) { ts[ts_len++] = 0x08; ts_len += varint(ts + ts_len, sec); }
        if (nanos) { ts[ts_len++] = 0x10; ts_len += varint(ts + ts_len, nanos); }
        uint8_t entity_len[10];
        size_t el = varint(entity_len, tmpl + 2 + ts_len);
        size_t data = head + el + tmpl + 2 + ts_len;
        if ((int64_t)(at + MCAP_HEADER + data) > cap) return -1;
        uint8_t *r = out + at;
        off[i] = (int64_t)at;
        r[0] = MCAP_MESSAGE;
        put_u64(r + 1, 2 + 4 + 8 + 8 + data);
        brp_put_u16(r + 9, (uint16_t)channel);
        brp_put_u32(r + 11, (uint32_t)(seq0 + i));
        put_u64(r + 15, (uint64_t)log[i]);
        put_u64(r + 23, (uint64_t)log[i]);
        uint8_t *d = r + MCAP_HEADER;
        memcpy(d, s->head, head);
        d += head;
        memcpy(d, entity_len, el);
        d += el;
        memcpy(d, s->tmpl, tmpl);
        double v[SCENE_VALUES];
        values(s, c + i * SCENE_COLUMNS, v);
        for (int k = 0; k < SCENE_VALUES; k++) memcpy(d + s->slot[k], &v[k], 8);
        d += tmpl;
        d[0] = 0x0a; /* SceneEntity.timestamp */
        d[1] = (uint8_t)ts_len;
        memcpy(d + 2, ts, ts_len);
        at += MCAP_HEADER + data;
    }
    return (int64_t)at;
}
