// The CUDA kernel's launch shape in text form (the render benchmark's --cuda-launch): what is read, what is refused.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "render/cuda/cuda_launch_shape.h"

namespace unveil {
namespace {

// The message of the std::invalid_argument that parsing `text` throws, or "" when it parses.
std::string refusal(const std::string& text) {
  try {
    parseCudaLaunchShapes(text);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

bool mentions(const std::string& message, const std::string& part) { return message.find(part) != std::string::npos; }

TEST(CudaLaunchShape, TheDefaultReadsBackFromItsName) {
  const CudaLaunchShape d{};
  EXPECT_EQ(cudaLaunchShapeName(d), "16x8:6");
  EXPECT_EQ(parseCudaLaunchShape(cudaLaunchShapeName(d)), d);
  EXPECT_EQ(cudaLaunchShapeProblem(d), "");
}

TEST(CudaLaunchShape, AListKeepsItsOrderAndItsTiles) {
  const std::vector<CudaLaunchShape> shapes = parseCudaLaunchShapes("8x8:8,32x4:6:tile,16x16:4");
  ASSERT_EQ(shapes.size(), 3u);
  EXPECT_EQ(shapes[0].blockX, 8);
  EXPECT_EQ(shapes[0].blockY, 8);
  EXPECT_EQ(shapes[0].minBlocksPerSm, 8);
  EXPECT_FALSE(shapes[0].warpTile);
  EXPECT_EQ(shapes[1].blockX, 32);
  EXPECT_EQ(shapes[1].blockY, 4);
  EXPECT_EQ(shapes[1].minBlocksPerSm, 6);
  EXPECT_TRUE(shapes[1].warpTile);
  EXPECT_EQ(cudaLaunchShapeName(shapes[1]), "32x4:6:tile");
  EXPECT_EQ(shapes[2].threads(), 256);
  EXPECT_EQ(shapes[2].residentThreads(), 1024);
}

TEST(CudaLaunchShape, TheOrderFollowsTheShapeAndChangesNotItsKernel) {
  for (const char* text : {"16x8:6:longest", "32x4:6:tile:longest", "32x4:6:longest:tile"}) {
    const CudaLaunchShape s = parseCudaLaunchShape(text);
    EXPECT_TRUE(s.longestFirst) << text;
    EXPECT_EQ(parseCudaLaunchShape(cudaLaunchShapeName(s)), s) << text;
    EXPECT_FALSE(cudaKernelShape(s).longestFirst);
    EXPECT_EQ(cudaKernelShape(s).warpTile, s.warpTile);
  }
  EXPECT_EQ(cudaLaunchShapeName(parseCudaLaunchShape("32x4:6:longest:tile")), "32x4:6:tile:longest");
  EXPECT_EQ(cudaKernelShape(parseCudaLaunchShape("16x8:6:longest")), CudaLaunchShape{});
  EXPECT_FALSE(parseCudaLaunchShape("16x8:6").longestFirst);
  EXPECT_EQ(refusal("16x8:6,16x8:6:longest"), "");  // the order makes it another shape to time
  for (const char* text : {"16x8:6:longest:longest", "16x8:6:tile:longest:tile", "16x8:6:longest:", "16x8:6::tile"}) {
    EXPECT_TRUE(mentions(refusal(text), "each once")) << text;
  }
}

// Skipping clear cells by their distances is another kernel, built for the default's register budget only and
// without the warp's tile.
TEST(CudaLaunchShape, CellDistancesAreTheirOwnKernelForOneBudget) {
  for (const char* text : {"16x8:6:cells", "8x8:12:cells:longest", "8x8:12:longest:cells", "32x8:3:cells"}) {
    const CudaLaunchShape s = parseCudaLaunchShape(text);
    EXPECT_TRUE(s.cellDistances) << text;
    EXPECT_EQ(parseCudaLaunchShape(cudaLaunchShapeName(s)), s) << text;
    EXPECT_TRUE(cudaKernelShape(s).cellDistances) << text;  // unlike the order, it changes the kernel
  }
  EXPECT_EQ(cudaLaunchShapeName(parseCudaLaunchShape("8x8:12:longest:cells")), "8x8:12:cells:longest");
  EXPECT_FALSE(cudaKernelShape(parseCudaLaunchShape("16x8:6:cells")) == CudaLaunchShape{});
  EXPECT_FALSE(parseCudaLaunchShape("16x8:6:longest").cellDistances);
  EXPECT_EQ(refusal("16x8:6,16x8:6:cells,16x8:6:cells:longest"), "");
  for (const char* text : {"16x8:4:cells", "16x8:8:cells", "32x4:6:tile:cells"}) {
    EXPECT_TRUE(mentions(refusal(text), "with :cells the kernel is built for 768")) << text;
  }
  EXPECT_TRUE(mentions(refusal("16x8:6:cells:cells"), "each once"));
  EXPECT_TRUE(mentions(refusal("16x8:6:ahead"), "each once"));
}

// Frames from 1920x1080 on get 8x8 blocks of the default's budget dearest first, smaller ones the default: both
// shapes the kernel is built for.
TEST(CudaLaunchShape, EachFrameSizeGetsABuiltShape) {
  EXPECT_EQ(cudaShapeForFrame(1280LL * 720), CudaLaunchShape{});
  EXPECT_EQ(cudaShapeForFrame(1920LL * 1080 - 1), CudaLaunchShape{});
  EXPECT_EQ(cudaLaunchShapeName(cudaShapeForFrame(1920LL * 1080)), "8x8:12:longest");
  EXPECT_EQ(cudaLaunchShapeName(cudaShapeForFrame(7680LL * 4320)), "8x8:12:longest");
  EXPECT_EQ(cudaLaunchShapeProblem(cudaShapeForFrame(7680LL * 4320)), "");
  EXPECT_EQ(cudaShapeForFrame(7680LL * 4320).residentThreads(), CudaLaunchShape{}.residentThreads());
}

TEST(CudaLaunchShape, ZeroSidesAndBlocksAreRefused) {
  EXPECT_TRUE(mentions(refusal("0x8:6"), "at least 1"));
  EXPECT_TRUE(mentions(refusal("16x0:6"), "at least 1"));
  EXPECT_TRUE(mentions(refusal("16x8:0"), "at least 1"));
  EXPECT_TRUE(mentions(refusal("-16x8:6"), "at least 1"));
  EXPECT_TRUE(mentions(refusal("16x8:33"), "at most 32 blocks"));
  EXPECT_TRUE(mentions(refusal("32x32:2147483647"), "at most 32 blocks"));  // the resident threads past int
}

TEST(CudaLaunchShape, BlocksPastTheCardsThreadLimitAreRefused) {
  EXPECT_TRUE(mentions(refusal("1000x1000:1"), "at most 1024 threads"));
  EXPECT_TRUE(mentions(refusal("64x32:1"), "at most 1024 threads"));  // 2048 threads, sides within the limit
  EXPECT_TRUE(mentions(refusal("2048x1:1"), "at most 1024 threads"));
  EXPECT_TRUE(mentions(refusal("16x8:99999999999"), "not a whole number"));  // past int
  EXPECT_TRUE(mentions(refusal("65536x65536:1"), "at most 1024 threads"));   // the product would overflow 32 bits
}

TEST(CudaLaunchShape, NonNumbersAndBrokenFormsAreRefused) {
  for (const char* text : {"", "16x8", "16x8:", "x8:6", "16x:6", "axb:6", "16x8:six", "16x8:6:fast", "16x8:6:tile:tile",
                           "16:8x6", "16 x8:6", "16x8:6,", ",16x8:6", "16x8:6,,8x8:8", "0x10x8:6", "1e3x8:1"}) {
    EXPECT_NE(refusal(text), "") << "'" << text << "' was accepted";
  }
  EXPECT_TRUE(mentions(refusal("16x8:six"), "'six' is not a whole number"));
  EXPECT_TRUE(mentions(refusal("16x8:6:fast"), ":tile"));
  EXPECT_TRUE(mentions(refusal("16x8"), "BXxBY:MINBLOCKS"));
  EXPECT_TRUE(mentions(refusal("16x8:6,"), "empty item"));
}

TEST(CudaLaunchShape, ShapesTheKernelIsNotBuiltForAreRefused) {
  // 16 x 8 threads x 7 blocks = 896 resident threads: no register budget of the kernel.
  const std::string why = refusal("16x8:7");
  EXPECT_TRUE(mentions(why, "896")) << why;
  EXPECT_TRUE(mentions(why, "512, 768, 1024")) << why;
  EXPECT_TRUE(mentions(refusal("12x4:16"), "multiple of 32"));  // 48 threads: a warp and a half
  EXPECT_TRUE(mentions(refusal("16x6:8:tile"), "multiple of 8x4"));
  EXPECT_TRUE(mentions(refusal("4x32:6:tile"), "multiple of 8x4"));
  EXPECT_EQ(refusal("16x6:8"), "");  // 96 threads, 768 resident: fine without the tile
}

TEST(CudaLaunchShape, AListHoldsEachShapeOnceAndAtMostTheLimit) {
  EXPECT_TRUE(mentions(refusal("8x8:8,16x8:6,8x8:8"), "listed twice"));
  EXPECT_EQ(refusal("8x8:8,8x8:8:tile"), "");  // the tile makes it another shape
  // Valid shapes with power-of-two sides, one more than a list may hold.
  std::vector<std::string> names;
  for (int bx = 1; bx <= kCudaMaxBlockThreads; bx *= 2) {
    for (int by = 1; bx * by <= kCudaMaxBlockThreads; by *= 2) {
      for (const int resident : kCudaResidentThreadChoices) {
        const CudaLaunchShape s{bx, by, resident / (bx * by), false};
        if (resident % (bx * by) == 0 && cudaLaunchShapeProblem(s).empty()) names.push_back(cudaLaunchShapeName(s));
      }
    }
  }
  ASSERT_GT(names.size(), static_cast<std::size_t>(kCudaMaxLaunchShapes));
  names.resize(kCudaMaxLaunchShapes + 1);
  std::string list = names[0];
  for (int i = 1; i < kCudaMaxLaunchShapes; ++i) list += "," + names[i];
  EXPECT_EQ(parseCudaLaunchShapes(list).size(), static_cast<std::size_t>(kCudaMaxLaunchShapes));
  list += "," + names.back();
  EXPECT_TRUE(mentions(refusal(list), "at most " + std::to_string(kCudaMaxLaunchShapes)));
}

}  // namespace
}  // namespace unveil
