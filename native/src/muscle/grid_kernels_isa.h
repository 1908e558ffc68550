// The instruction-set builds of the grid kernels (grid_kernels.h). Each returns nullptr where its
// unit was not compiled for that instruction set; the caller checks that the CPU runs it.
#pragma once

#include "musclerig/muscle/grid_kernels.h"

namespace musclerig::muscle::detail {

const GridKernels* avx2_grid_table();
const GridKernels* avx512_grid_table();

}  // namespace musclerig::muscle::detail
