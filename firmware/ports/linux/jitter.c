/* Wake-up latency histogram of the Linux port (see jitter.h). */
#include "jitter.h"

#include <math.h>
#include <string.h>

void jitter_reset(jitter *j)
{
    memset(j, 0, sizeof *j);
    j->min_ns = UINT64_MAX;
}

void jitter_add(jitter *j, int64_t latency_ns)
{
    uint64_t ns = latency_ns < 0 ? 0u : (uint64_t)latency_ns;
    uint64_t bin = ns / 1000u;
    if (bin > JITTER_BINS - 1u) bin = JITTER_BINS - 1u;
    j->hist[bin]++;
    j->count++;
    j->sum_ns += (double)ns;
    if (ns > j->max_ns) j->max_ns = ns;
    if (ns < j->min_ns) j->min_ns = ns;
}

double jitter_mean_us(const jitter *j) { return j->count == 0u ? 0.0 : j->sum_ns / (double)j->count / 1000.0; }

double jitter_quantile_us(const jitter *j, double p)
{
    uint64_t need;
    uint64_t cum = 0u;
    double max_us = (double)j->max_ns / 1000.0;
    if (j->count == 0u) return 0.0;
    if (p <= 0.0) p = 1e-12;
    if (p > 1.0) p = 1.0;
    need = (uint64_t)ceil(p * (double)j->count);
    if (need == 0u) need = 1u;
    for (uint32_t b = 0; b < JITTER_BINS; b++) {
        cum += j->hist[b];
        if (cum >= need) {
            double edge = b == JITTER_BINS - 1u ? max_us : (double)(b + 1u);
            return edge < max_us ? edge : max_us;
        }
    }
    return max_us;
}
