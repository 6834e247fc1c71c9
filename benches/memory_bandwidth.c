// Memory bandwidth of this machine (the roofline under docs/results/bench/):
// gcc -O3 -march=native -fopenmp benches/memory_bandwidth.c -o /tmp/mb && OMP_NUM_THREADS=2 /tmp/mb
// STREAM-like copy/triad bandwidth, f32, arrays of N, T threads (OpenMP).
#include <stdio.h>
#include <stdlib.h>
#include <omp.h>
#define N (32*1000*1000)
int main(){
  float *a=aligned_alloc(64,N*4),*b=aligned_alloc(64,N*4),*c=aligned_alloc(64,N*4);
  #pragma omp parallel for
  for(long i=0;i<N;i++){a[i]=1;b[i]=2;c[i]=0;}
  double best_copy=1e9,best_triad=1e9;
  for(int r=0;r<10;r++){
    double t=omp_get_wtime();
    #pragma omp parallel for
    for(long i=0;i<N;i++) c[i]=a[i];
    t=omp_get_wtime()-t; if(t<best_copy)best_copy=t;
    t=omp_get_wtime();
    #pragma omp parallel for
    for(long i=0;i<N;i++) a[i]=b[i]+1.5f*c[i];
    t=omp_get_wtime()-t; if(t<best_triad)best_triad=t;
  }
  printf("threads %d copy %.1f GB/s triad %.1f GB/s (%.3f)\n",omp_get_max_threads(),2.0*N*4/best_copy/1e9,3.0*N*4/best_triad/1e9,a[5]);
  return 0;
}
