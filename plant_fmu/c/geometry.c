/* Geometry of the line, the grippers and the obstacle: positions, line frame, collisions. */
#include "geometry.h"

#include <math.h>

#include "dynamics.h"

/* Jaw centres: B's is at the end of link 2; A's sits line_y above its joint (across the line),
 * where the line is when A holds at the start. */
static void jaws(const Plant *m, GeomPoints *pt) {
    const double off = m->v.p.line_y * m->call.line_cos;
    pt->jx[PLANT_GRIP_A] = pt->x[PLANT_GRIP_A] - off * m->call.line_sin;
    pt->jy[PLANT_GRIP_A] = pt->y[PLANT_GRIP_A] + off * m->call.line_cos;
    pt->jx[PLANT_GRIP_B] = pt->x[PLANT_GRIP_B];
    pt->jy[PLANT_GRIP_B] = pt->y[PLANT_GRIP_B];
}

void geom_points_sc(const Plant *m, const double q[DYN_NQ], const double sc[4], GeomPoints *pt) {
    const PlantState *s = &m->s;
    const PlantGeo *G = &s->geo;
    const double rx = q[DYN_QX], ry = q[DYN_QY];
    pt->ex = rx + G->l1 * sc[0];
    pt->ey = ry - G->l1 * sc[1];
    const double tx = pt->ex + G->l2 * sc[2];
    const double ty = pt->ey - G->l2 * sc[3];
    const int r = s->root;
    pt->x[r] = rx; pt->y[r] = ry;
    pt->x[1 - r] = tx; pt->y[1 - r] = ty;
    jaws(m, pt);
}

void geom_points(const Plant *m, const double q[DYN_NQ], GeomPoints *pt) {
    const double t1 = q[DYN_QT1], t12 = q[DYN_QT1] + q[DYN_QT2];
    const double sc[4] = {sin(t1), cos(t1), sin(t12), cos(t12)};
    geom_points_sc(m, q, sc, pt);
}

void geom_begin(Plant *m) {
    const PlantParams *p = &m->v.p;
    PlantCall *c = &m->call;
    c->line_cos = cos(p->line_slope);
    c->line_sin = sin(p->line_slope);
    c->contact_pos = geom_contact_pos(p);
    c->capture_radius = geom_capture_radius(p);
    c->release_dist = c->capture_radius + 0.5 * p->d_line;
    const double len[2] = {p->l1, p->l2};
    for (int g = 0; g < 2; g++) c->link_f[g] = fmax(len[g] - 0.5 * p->jaw_opening, 0.0) / len[g];
}

/* Line frame: along = (r - r0).t, dist = -(r - r0).n (positive below the line). */

void geom_to_line(const Plant *m, double x, double y, double *along, double *dist) {
    const double ct = m->call.line_cos, st = m->call.line_sin;
    const double dx = x, dy = y - m->v.p.line_y;
    *along = dx * ct + dy * st;
    *dist = dx * st - dy * ct;
}


/* Does the segment a->b (line frame) meet the rectangle [a0,a1] x [d0,d1]? (Liang-Barsky) */
static bool segment_hits_box(double a_a, double d_a, double a_b, double d_b, double a0, double a1,
                             double d0, double d1) {
    double t0 = 0.0, t1 = 1.0;
    const double da = a_b - a_a, dd = d_b - d_a;
    const double pp[4] = {-da, da, -dd, dd};
    const double qq[4] = {a_a - a0, a1 - a_a, d_a - d0, d1 - d_a};
    for (int i = 0; i < 4; i++) {
        if (pp[i] == 0.0) {
            if (qq[i] < 0.0) return false;
        } else {
            const double r = qq[i] / pp[i];
            if (pp[i] < 0.0) { if (r > t1) return false; if (r > t0) t0 = r; }
            else { if (r < t0) return false; if (r < t1) t1 = r; }
        }
    }
    return true;
}

double geom_contact_pos(const PlantParams *p) { return 1.0 - p->d_line / p->jaw_opening; }
double geom_capture_radius(const PlantParams *p) { return 0.5 * (p->jaw_opening - p->d_line); }

/* The room of a segment a -> b (line frame) from the rectangle [a0,a1] x [d0,d1]: the largest
 * margin by which both ends lie beyond one side of it (0 when no side has both). Ends that each
 * move less than that stay beyond that side, so the segment still misses. */
static double segment_room(double a_a, double d_a, double a_b, double d_b, double a0, double a1,
                           double d0, double d1) {
    const double beyond[4] = {plant_min(a0 - a_a, a0 - a_b), plant_min(a_a - a1, a_b - a1),
                              plant_min(d0 - d_a, d0 - d_b), plant_min(d_a - d1, d_b - d1)};
    double room = 0.0;
    for (int i = 0; i < 4; i++) room = plant_max(beyond[i], room);
    return room;
}

/* A gripper's jaw may touch the line when it can take it in (or holds it). Passed, *room is
 * lowered to the margin of each test that decided it, with the gripper's position as it is. */
static bool jaw_hits_line(const Plant *m, PlantState *s, int g, double d, double *room) {
    const PlantParams *p = &m->v.p;
    if (s->hold[g]) return false;
    if (s->leaving[g]) {
        if (fabs(d) <= m->call.release_dist) {
            *room = plant_min(m->call.release_dist - fabs(d), *room);
            return false;
        }
        s->leaving[g] = false;
    }
    const double gap = p->jaw_opening * (1.0 - s->grip[g]);
    const bool hit = (gap < p->d_line && d < 0.5 * p->d_line) || d < -0.5 * p->jaw_opening;
    if (!hit) {
        *room = plant_min(d + 0.5 * p->jaw_opening, *room);
        if (gap < p->d_line) *room = plant_min(d - 0.5 * p->d_line, *room);
    }
    return hit;
}

const char *geom_find_collision(Plant *m, const double sc[4], double *room_out) {
    const PlantParams *p = &m->v.p;
    PlantState *s = &m->s;
    GeomPoints pt;
    geom_points_sc(m, s->q, sc, &pt);
    double aa[2], ad[2], ea, ed, ja, jd_jaw[2];
    for (int g = 0; g < 2; g++) {
        geom_to_line(m, pt.x[g], pt.y[g], &aa[g], &ad[g]);
        geom_to_line(m, pt.jx[g], pt.jy[g], &ja, &jd_jaw[g]);
    }
    geom_to_line(m, pt.ex, pt.ey, &ea, &ed);
    const double r = 0.5 * p->d_line;
    const char *what = NULL;
    double room = HUGE_VAL;  /* the smallest margin of the tests passed, m */
    /* the line against each link up to its jaw (the last jaw_opening/2 at the gripper end) */
    for (int g = 0; g < 2 && !what; g++) {
        const double jd = ed + m->call.link_f[g] * (ad[g] - ed);
        /* a gripper holding (or just releasing) the conductor has it in its jaw: its own link
         * meets the line only if the elbow end crosses it (B's joint is on the line axis, so at
         * a shallow link angle the link beside the jaw is within r of it without touching) */
        const double d_link = (s->hold[g] || s->leaving[g]) ? ed : plant_min(ed, jd);
        room = plant_min(d_link - r, room);
        if (d_link < r) what = g == PLANT_GRIP_A ? "link 1 hit the line" : "link 2 hit the line";
        else if (jaw_hits_line(m, s, g, jd_jaw[g], &room))
            what = g == PLANT_GRIP_A ? "gripper A hit the line" : "gripper B hit the line";
    }
    if (!what && p->obstacle_length > 0.0 && p->obstacle_height > 0.0) {
        const double a0 = p->obstacle_x - 0.5 * p->obstacle_length;
        const double a1 = p->obstacle_x + 0.5 * p->obstacle_length;
        const double h = p->obstacle_height;
        if (segment_hits_box(aa[PLANT_GRIP_A], ad[PLANT_GRIP_A], ea, ed, a0, a1, 0.0, h))
            what = "link 1 or gripper A hit the obstacle";
        else if (segment_hits_box(ea, ed, aa[PLANT_GRIP_B], ad[PLANT_GRIP_B], a0, a1, 0.0, h))
            what = "link 2 or gripper B hit the obstacle";
        else
            room = plant_min(plant_min(segment_room(aa[PLANT_GRIP_A], ad[PLANT_GRIP_A], ea, ed, a0, a1, 0.0, h),
                                       segment_room(ea, ed, aa[PLANT_GRIP_B], ad[PLANT_GRIP_B], a0, a1, 0.0, h)),
                             room);
    }
    if (room_out) *room_out = what ? 0.0 : room;
    return what;
}
