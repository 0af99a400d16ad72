/* A configuration as a binary blob, for a firmware that has no command line and no strtod
 * (the STM32 build: QEMU's loader puts the blob in RAM; on a board, the debugger does;
 * docs/pil.md). Fields by name, as --set key=value gives them, so the blob does not depend on
 * the struct's layout. Little-endian:
 *
 *   u32 magic BRA_CONFIG_BLOB_MAGIC, u16 body length, u16 CRC-16 of the body (brp_crc16),
 *   body: repeated { u8 name length, name bytes, u8 index, f64 value }
 *
 * bench/loop/qemu.py writes it. */
#ifndef BRA_CONFIG_BLOB_H
#define BRA_CONFIG_BLOB_H

#include <stddef.h>
#include <stdint.h>

#include "bra_config.h"

#define BRA_CONFIG_BLOB_MAGIC 0x43415242u /* "BRAC" */
#define BRA_CONFIG_BLOB_HEADER 8u

/* Apply blob[0..cap) to cfg. 0 when there is no blob (no magic: run the defaults), 1 when one
 * was applied whole, -1 when a blob is there but is not valid (length, CRC, an unknown name, a
 * value a field refuses): cfg may then be partly changed and must not be used. */
int bra_config_apply_blob(bra_config_t *cfg, const uint8_t *blob, size_t cap);

#endif /* BRA_CONFIG_BLOB_H */
