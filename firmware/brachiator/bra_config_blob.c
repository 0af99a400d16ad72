/* See bra_config_blob.h. */
#include "bra_config_blob.h"

#include <string.h>

#include "brp_framing.h"

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

int bra_config_apply_blob(bra_config_t *cfg, const uint8_t *blob, size_t cap)
{
    char name[64];
    size_t len, off;
    if (cap < BRA_CONFIG_BLOB_HEADER || get_u32(blob) != BRA_CONFIG_BLOB_MAGIC)
        return 0;
    len = brp_get_u16(blob + 4);
    if (len > cap - BRA_CONFIG_BLOB_HEADER ||
        brp_crc16(blob + BRA_CONFIG_BLOB_HEADER, len) != brp_get_u16(blob + 6))
        return -1;
    blob += BRA_CONFIG_BLOB_HEADER;
    for (off = 0; off < len;) {
        size_t k = blob[off];
        uint64_t bits;
        double v;
        if (k == 0 || k >= sizeof name || off + 1u + k + 9u > len)
            return -1;
        memcpy(name, blob + off + 1u, k);
        name[k] = '\0';
        bits = (uint64_t)get_u32(blob + off + 2u + k) |
               (uint64_t)get_u32(blob + off + 6u + k) << 32;
        memcpy(&v, &bits, sizeof v);
        if (bra_config_set(cfg, name, blob[off + 1u + k], v) != 0)
            return -1;
        off += 1u + k + 9u;
    }
    return 1;
}
