/* The AMX tile unit's raw bf16 rate on this CPU: four independent TDPBF16PS chains on tiles
 * already in registers (no loads, no packing), the ceiling the bf16 products of
 * `rlfc train --precision bf16` are measured against (docs/performance.md). Build and run:
 *   gcc -O2 -mamx-tile -mamx-bf16 amx_peak.c -o amx_peak && taskset -c 1 ./amx_peak
 */
#include <immintrin.h>
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <unistd.h>
#include <sys/syscall.h>
#include <time.h>
#define ARCH_REQ_XCOMP_PERM 0x1023
#define XFEATURE_XTILEDATA 18
typedef struct { uint8_t palette_id, start_row, reserved[14]; uint16_t colsb[16]; uint8_t rows[16]; } __attribute__((packed)) tilecfg;
static double now(){struct timespec t;clock_gettime(CLOCK_MONOTONIC,&t);return t.tv_sec+t.tv_nsec*1e-9;}
int main(){
  long r = syscall(SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA);
  printf("arch_prctl: %ld\n", r); if (r) return 1;
  tilecfg cfg; memset(&cfg,0,sizeof cfg); cfg.palette_id=1;
  for(int i=0;i<8;i++){cfg.colsb[i]=64;cfg.rows[i]=16;}
  _tile_loadconfig(&cfg);
  static uint16_t A[16*32] __attribute__((aligned(64))), B[16*32] __attribute__((aligned(64)));
  static float C[16*16] __attribute__((aligned(64)));
  for(int i=0;i<16*32;i++){A[i]=0x3f80; B[i]=0x3f80;} // 1.0 bf16
  _tile_zero(0); _tile_loadd(1,A,64); _tile_loadd(2,B,64);
  _tile_dpbf16ps(0,1,2); _tile_stored(0,C,64);
  printf("C[0]=%f (expect 32)\n",C[0]);
  long n=20000000; double t0=now();
  for(long i=0;i<n;i++){ _tile_dpbf16ps(0,1,2); _tile_dpbf16ps(3,1,2); _tile_dpbf16ps(4,1,2); _tile_dpbf16ps(5,1,2);}
  double t=now()-t0; printf("%.1f GFLOP/s\n", 4.0*n*16*16*32*2/t*1e-9);
  _tile_release(); return 0;}
