/* Throughput of the C codec on a full sensor frame, for benchmarks/bench_codec.py.
 * Usage: bench_codec ITERATIONS   -> prints "name ops_per_second" lines. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "brp_framing.h"
#include "brp_messages.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void fill(brp_sensors_t *f, uint32_t i)
{
    f->imu1_gyro.imu1_gx = (int16_t)(i * 7u);
    f->imu1_gyro.imu1_gy = -123;
    f->imu1_gyro.imu1_gz = 4567;
    f->imu1_gyro.imu1_temp = 300;
    f->imu1_acc.imu1_ax = 1000;
    f->imu1_acc.imu1_ay = -16000;
    f->imu1_acc.imu1_az = 12;
    f->imu1_mag.imu1_mx = 200;
    f->imu1_mag.imu1_my = -200;
    f->imu1_mag.imu1_mz = 50;
    f->imu2_gyro = (brp_imu2_gyro_t){11, -22, 33, 301};
    f->imu2_acc = (brp_imu2_acc_t){-1000, 16000, -12};
    f->imu2_mag = (brp_imu2_mag_t){-201, 199, -51};
    f->joints.enc_counts = (int32_t)i;
    f->joints.pot_adc = (uint16_t)(i & 0xFFFu);
    f->joints.motor_current_adc = 2048;
    f->line_ir.ir_adc = 3000;
    f->sensor_sync.bench_time_us = i * 1000u;
    f->sensor_sync.seq = i;
}

int main(int argc, char **argv)
{
    long iters = argc > 1 ? atol(argv[1]) : 1000000L;
    brp_sensors_t f, g;
    brp_msg_t msgs[BRP_SENSORS_NMSG], back[BRP_SENSORS_NMSG];
    uint8_t payload[BRP_MAX_PAYLOAD], packet[BRP_MAX_PACKET];
    static brp_decoder_t dec;
    volatile uint32_t sink = 0;
    double t0, dt;
    long i;

    memset(&f, 0, sizeof f);
    /* codec only: struct -> messages -> struct */
    t0 = now();
    for (i = 0; i < iters; i++) {
        fill(&f, (uint32_t)i);
        if (brp_sensors_encode(&f, msgs) < 0 || brp_sensors_decode(&g, msgs, BRP_SENSORS_NMSG))
            return 1;
        sink += g.sensor_sync.seq;
    }
    dt = now() - t0;
    printf("c_codec %.0f\n", (double)iters / dt);

    /* the whole serial path: encode, frame, CRC+COBS, decode byte by byte, unpack, decode */
    brp_decoder_init(&dec, 1, BRP_PROTOCOL_VERSION);
    t0 = now();
    for (i = 0; i < iters; i++) {
        int len, plen, j;
        size_t n = 0;
        fill(&f, (uint32_t)i);
        if (brp_sensors_encode(&f, msgs) < 0)
            return 1;
        plen = brp_frame_pack(BRP_PROTOCOL_VERSION, msgs, BRP_SENSORS_NMSG, payload,
                              sizeof payload);
        len = brp_packet_encode(payload, (size_t)plen, packet, sizeof packet);
        for (j = 0; j < len; j++) {
            if (brp_decoder_push(&dec, packet[j]) == 1) {
                if (brp_frame_unpack(BRP_PROTOCOL_VERSION, dec.payload, dec.payload_len, back,
                                     BRP_SENSORS_NMSG, &n) != BRP_OK ||
                    brp_sensors_decode(&g, back, n) != BRP_OK)
                    return 1;
                sink += g.sensor_sync.seq;
            }
        }
    }
    dt = now() - t0;
    printf("c_wire %.0f\n", (double)iters / dt);

    /* baseline: copying the same 58 data bytes in and out */
    t0 = now();
    for (i = 0; i < iters; i++) {
        fill(&f, (uint32_t)i);
        memcpy(payload, &f, sizeof f < sizeof payload ? sizeof f : sizeof payload);
        memcpy(&g, payload, sizeof g);
        sink += g.sensor_sync.seq;
    }
    dt = now() - t0;
    printf("c_memcpy %.0f\n", (double)iters / dt);
    return sink == 12345u ? 2 : 0;
}
