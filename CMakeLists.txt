# rsm-render: the C core (a static library), its CPython 3.11 extension (placed into
# addon/rsm_render/ where the addon imports it) and the C tests.
cmake_minimum_required(VERSION 3.18)
project(rsm_render C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(RSM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RSM_PYTHON "Build the CPython extension" ON)
option(RSM_TESTS "Build the C tests" ON)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# The core never reads errno or the floating-point exception flags: without these, sqrtf keeps
# its error path and selects stay branches, and the gather's loops stay scalar. Neither changes
# a result (no reassociation, no fused multiply-add: every machine computes the same pixels).
add_compile_options(-fno-math-errno -fno-trapping-math -ffp-contract=off)
if(CMAKE_BUILD_TYPE STREQUAL "Release")
  add_compile_options(-O3)
endif()
if(RSM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

# gcc's generic tuning emulates the gather's texel loads (AVX2 vgatherdps) with one insert per
# lane; tuned for recent Intel cores it uses the gather instruction. Tuning chooses among
# instructions of the same ISA: the baseline clone still runs on any x86-64.
if(CMAKE_C_COMPILER_ID STREQUAL "GNU" AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set_source_files_properties(csrc/rsm_gather.c PROPERTIES COMPILE_OPTIONS "-mtune=intel")
endif()

find_package(Threads REQUIRED)
# Embree 3 (Debian's libembree-dev), the ray tracer of the ray-query stage (csrc/rsm_rays.c).
find_package(embree 3 REQUIRED)

add_library(rsm_core STATIC
  csrc/rsm_context.c
  csrc/rsm_validate.c
  csrc/rsm_raster.c
  csrc/rsm_light.c
  csrc/rsm_shadow.c
  csrc/rsm_reflective.c
  csrc/rsm_gather.c
  csrc/rsm_interp.c
  csrc/rsm_bounces.c
  csrc/rsm_render.c
  csrc/rsm_plan.c
  csrc/rsm_occluders.c
  csrc/rsm_texture.c
  csrc/rsm_albedo_cache.c
  csrc/rsm_program.c
  csrc/rsm_surface.c
  csrc/rsm_bsdf.c
  csrc/rsm_rays.c
  csrc/rsm_world.c
  csrc/rsm_sky.c
  csrc/rsm_light_grid.c
  csrc/rsm_coverage.c
  csrc/rsm_emission.c
  csrc/rsm_world_stage.c
  csrc/rsm_emission_stage.c
  csrc/rsm_light_tree.c
  csrc/rsm_many_lights.c)
target_include_directories(rsm_core PUBLIC csrc)
target_link_libraries(rsm_core PUBLIC embree Threads::Threads m)

if(RSM_PYTHON)
  # Blender 4.x (pip bpy) and Debian's Blender 3.4 both run CPython 3.11.
  find_package(Python3 3.11 EXACT REQUIRED COMPONENTS Interpreter Development.Module)
  Python3_add_library(_core MODULE WITH_SOABI csrc/rsm_binding.c)
  target_link_libraries(_core PRIVATE rsm_core)
  # Where the extension is written: the addon, or elsewhere for a sanitizer build of it
  # (tests/run_binding_fuzz.sh) that must not replace the addon's own.
  set(RSM_EXTENSION_DIR ${CMAKE_CURRENT_SOURCE_DIR}/addon/rsm_render CACHE PATH
      "Directory the CPython extension is written to")
  # The add-on zip carries the shared libraries the core links (Embree and TBB) beside it: the
  # core looks in its own folder first. DT_RPATH rather than DT_RUNPATH, so that Embree's own
  # dependency (TBB) is looked for there too.
  set_target_properties(_core PROPERTIES
    LIBRARY_OUTPUT_DIRECTORY ${RSM_EXTENSION_DIR}
    BUILD_RPATH "$ORIGIN")
  target_link_options(_core PRIVATE "LINKER:--disable-new-dtags")
  # The installable add-on zip with this core inside, in dist/ (tools/build_zip.py).
  add_custom_target(addon_zip
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/build_zip.py --no-build
            --python ${Python3_EXECUTABLE}
    DEPENDS _core
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    VERBATIM)
endif()

if(RSM_TESTS)
  enable_testing()
  file(GLOB RSM_C_TESTS ${CMAKE_CURRENT_SOURCE_DIR}/tests/c/test_*.c)
  foreach(src ${RSM_C_TESTS})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE rsm_core)
    add_test(NAME ${name} COMMAND ${name})
  endforeach()
endif()
