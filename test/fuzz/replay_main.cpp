// A main() for the fuzz targets in builds without libFuzzer (any compiler): runs
// LLVMFuzzerTestOneInput once on every file given, or on every regular file of every
// directory given (sorted, so the order is reproducible). A missing directory is skipped.
// ctest replays the committed corpus and the regression inputs of test/fuzz/ with it
// (test/fuzz/fuzz.cmake); a finding shows as a crash, an uncaught exception or a sanitizer
// report. Prints the number of inputs run.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {

int run_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "replay: cannot read %s\n", p.string().c_str());
    return 1;
  }
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::fprintf(stderr, "replay: %s\n", p.string().c_str());
  LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  int errors = 0;
  std::size_t runs = 0;
  for (int i = 1; i < argc; ++i) {
    const fs::path arg(argv[i]);
    if (fs::is_directory(arg)) {
      std::vector<fs::path> files;
      for (const auto& e : fs::directory_iterator(arg))
        if (e.is_regular_file()) files.push_back(e.path());
      std::sort(files.begin(), files.end());
      for (const auto& f : files) {
        errors += run_file(f);
        ++runs;
      }
    } else if (fs::exists(arg)) {
      errors += run_file(arg);
      ++runs;
    }
  }
  std::printf("replay: %zu inputs\n", runs);
  return errors == 0 && runs > 0 ? 0 : 1;
}
