// SPDX-License-Identifier: Apache-2.0
// simd_level.h (private to lskit::core) — the widest instruction set the hand-vectorised kernels
// (the batched quadric kernels, the union's sphere kernels) may use on this processor.
#pragma once

#include <algorithm>
#include <cstdlib>
#include <cstring>

namespace lskit::detail {

/// 2 = AVX-512 (F, DQ, VL), 1 = AVX2, 0 = baseline: what the processor has (x86-64 with GCC or
/// Clang; 0 elsewhere), lowered by the environment variable LSKIT_SIMD (avx512, avx2 or base; any
/// other value means base), for testing every variant on one machine; never raised above what the
/// processor has. Read once.
inline int simdLevel()
{
    static const int level = [] {
        int best = 0;
#if defined(__GNUC__) && defined(__x86_64__)
        __builtin_cpu_init();
        if (__builtin_cpu_supports("avx2")) best = 1;
        if (best && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
            __builtin_cpu_supports("avx512vl"))
            best = 2;
#endif
        if (const char* env = std::getenv("LSKIT_SIMD")) {
            const int asked = !std::strcmp(env, "avx512") ? 2 : !std::strcmp(env, "avx2") ? 1 : 0;
            best = std::min(best, asked);
        }
        return best;
    }();
    return level;
}

} // namespace lskit::detail
