/* The engine's three 400-300 products (and two small ones) through a CBLAS sgemm, one thread:
 * the ceiling a BLAS would give rlfc's update (docs/performance.md). Build and run:
 *   gcc -O2 blas_sgemm.c -o blas_sgemm_openblas -I/usr/include/x86_64-linux-gnu/openblas-pthread -lopenblas
 *   gcc -O2 blas_sgemm.c -o blas_sgemm_mkl -L$MKLDIR -l:libmkl_rt.so.3   (MKL from PyPI: pip install mkl)
 *   OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 taskset -c 1 ./blas_sgemm_...
 */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <cblas.h>
static double now(){struct timespec t;clock_gettime(CLOCK_MONOTONIC,&t);return t.tv_sec+t.tv_nsec*1e-9;}
static void run(const char*name,int ta,int tb,int m,int k,int n){
  float*a=malloc(sizeof(float)*m*k),*b=malloc(sizeof(float)*k*n),*c=malloc(sizeof(float)*m*n);
  for(int i=0;i<m*k;i++)a[i]=(i%7)*0.1f; for(int i=0;i<k*n;i++)b[i]=(i%5)*0.1f; for(int i=0;i<m*n;i++)c[i]=0;
  int lda= ta? m:k, ldb= tb? k:n;
  for(int w=0;w<50;w++) cblas_sgemm(CblasRowMajor,ta?CblasTrans:CblasNoTrans,tb?CblasTrans:CblasNoTrans,m,n,k,1.0f,a,lda,b,ldb,1.0f,c,n);
  int it=400; double t0=now();
  for(int w=0;w<it;w++) cblas_sgemm(CblasRowMajor,ta?CblasTrans:CblasNoTrans,tb?CblasTrans:CblasNoTrans,m,n,k,1.0f,a,lda,b,ldb,1.0f,c,n);
  double t=now()-t0; printf("%-40s %6.1f GFLOP/s\n",name,2.0*m*n*k*it/t*1e-9);
}
int main(){
  run("forward 256x400 -> 300 (NN)",0,0,256,400,300);
  run("weight grad X^T dZ 400x256x300 (TN)",1,0,400,256,300);
  run("input grad dZ W^T 256x300->400 (NT)",0,1,256,300,400);
  run("forward 256x4 -> 400",0,0,256,4,400);
  run("forward 128x64->64",0,0,128,64,64);
  return 0;}
