/*
 * fw_compiler.h - the compiler-specific parts of the firmware behind macros, each with a
 * portable fallback, so the sources build on any C99 compiler and any width of int (16-bit
 * int and char on a C2000, 32-bit on Cortex-M; checked with avr-gcc, a 16-bit-int compiler).
 *
 *   FW_UNROLL_24   before a loop of 24 iterations: unroll it fully (gcc >= 8, clang); nothing
 *                  elsewhere (the same result, the loop kept).
 *   FW_CLZ32(v)    leading zero bits of a uint32_t v != 0, as uint32_t (0..31): the builtin of
 *                  the integer type that is exactly 32 bits wide (unsigned int or unsigned
 *                  long); undefined when neither is, then FW_HAVE_CLZ32 is 0 and the caller
 *                  uses a portable loop.
 */
#ifndef FW_COMPILER_H
#define FW_COMPILER_H

#include <limits.h>
#include <stdint.h>

#if defined(__clang__)
#define FW_UNROLL_24 _Pragma("unroll 24")
#elif defined(__GNUC__) && (__GNUC__ >= 8)
#define FW_UNROLL_24 _Pragma("GCC unroll 24")
#else
#define FW_UNROLL_24
#endif

#if defined(__GNUC__) && (UINT_MAX == 0xFFFFFFFFu)
#define FW_HAVE_CLZ32 1
#define FW_CLZ32(v)   ((uint32_t)__builtin_clz(v))
#elif defined(__GNUC__) && (ULONG_MAX == 0xFFFFFFFFu)
#define FW_HAVE_CLZ32 1
#define FW_CLZ32(v)   ((uint32_t)__builtin_clzl(v))
#else
#define FW_HAVE_CLZ32 0
#endif

#endif /* FW_COMPILER_H */
