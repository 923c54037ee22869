# The general engine: depends on core only, never on tire/ or vehicle/.
vbif_add_library(continuation)
find_package(Threads REQUIRED)
target_link_libraries(vbif_continuation PUBLIC vbif::core
  PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
