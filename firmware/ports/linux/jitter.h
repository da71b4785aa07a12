/**
 * @file jitter.h
 * Wake-up latency statistics of the Linux port's timer: count, mean, max and
 * percentiles from a histogram of 1 us bins (0 .. JITTER_BINS - 2 us, the
 * last bin collects everything above). Pure C, fixed size, no heap.
 */
#ifndef JITTER_H
#define JITTER_H

#include <stdint.h>

/** Histogram bins of 1 us; the last one is the overflow bin (>= JITTER_BINS - 1 us). */
#define JITTER_BINS 20001u

/** Latency statistics (caller-allocated; about 80 kB). */
typedef struct {
    uint64_t count;        /**< samples */
    double sum_ns;         /**< sum of the latencies, ns */
    uint64_t max_ns;       /**< largest latency, ns */
    uint64_t min_ns;       /**< smallest latency, ns */
    uint32_t hist[JITTER_BINS];
} jitter;

/** Clear all statistics. */
void jitter_reset(jitter *j);
/** Add one latency, ns: wake-up time minus the ideal time of the oldest timer expiration not yet served
 *  (so a wake-up that missed a period counts as > 1 period); negative values count as 0. */
void jitter_add(jitter *j, int64_t latency_ns);
/** Mean latency, us (0 without samples). */
double jitter_mean_us(const jitter *j);
/** p-quantile (0 < p <= 1), us: the upper edge of the first bin whose cumulative count reaches
 *  ceil(p * count), so it is >= the true quantile by less than 1 us; the maximum if that is smaller;
 *  0 without samples. */
double jitter_quantile_us(const jitter *j, double p);

#endif /* JITTER_H */
