/**
 * @file fuzz_util.h
 * Helpers shared by the libFuzzer harnesses: a byte reader over the fuzz
 * input (reads past the end give 0, so every input is valid) and FUZZ_CHECK,
 * which prints the failed invariant and aborts (libFuzzer then saves the
 * input as a crash file).
 */
#ifndef FUZZ_UTIL_H
#define FUZZ_UTIL_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nsm_scalar.h"

/** Abort with a message when an invariant does not hold. */
#define FUZZ_CHECK(cond)                                                                      \
    do {                                                                                      \
        if (!(cond)) {                                                                        \
            fprintf(stderr, "%s:%d: invariant violated: %s [%s]\n", __FILE__, __LINE__, #cond, \
                    NSM_VARIANT_NAME);                                                        \
            abort();                                                                          \
        }                                                                                     \
    } while (0)

/** Cursor over the fuzz input. */
typedef struct {
    const uint8_t *p;
    size_t n, pos;
} fuzz_in;

static inline int fuzz_more(const fuzz_in *in) { return in->pos < in->n; }

static inline uint8_t fuzz_u8(fuzz_in *in) { return in->pos < in->n ? in->p[in->pos++] : 0u; }

static inline uint16_t fuzz_u16(fuzz_in *in)
{
    uint16_t lo = fuzz_u8(in);
    return (uint16_t)(lo | (uint16_t)(fuzz_u8(in) << 8));
}

static inline uint32_t fuzz_u32(fuzz_in *in)
{
    uint32_t v = fuzz_u16(in);
    return v | ((uint32_t)fuzz_u16(in) << 16);
}

/** binary32 bit pattern -> float (the wire format of every float signal). */
static inline float fuzz_f32(uint32_t bits)
{
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static inline uint32_t fuzz_f32_bits(float f)
{
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b;
}

/** Little-endian u32 from a frame's payload. */
static inline uint32_t fuzz_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

#endif /* FUZZ_UTIL_H */
