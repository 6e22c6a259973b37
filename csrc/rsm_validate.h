/* rsm_validate.h: input checks and the limits they enforce. */
#ifndef RSM_VALIDATE_H
#define RSM_VALIDATE_H

#include "rsm.h"

#define RSM_MAX_RESOLUTION 65536
#define RSM_MAX_MAP_SIZE 8192
#define RSM_MAX_ELEMENTS (1 << 30)
#define RSM_MAX_TEXTURE_SIZE 65536 /* texels per side */
#define RSM_MAX_COORD 1e8f /* m: beyond it float positions are spaced 8 m apart */

rsm_status rsm_validate_scene(const rsm_scene *scene, char *error);
/* One program's code (rsm_program.h): every opcode and operand in range for n_regs registers
   and the scene's textures and per-vertex inputs (sc may be NULL: none). defined (NULL: not
   checked): n_regs flags of the registers set so far (the constants), each read must find
   set; the code's writes are added. */
rsm_status rsm_program_check_code(const rsm_scene *sc, const int32_t *code, size_t n_code,
                                  int32_t n_regs, unsigned char *defined, const char *where,
                                  char *error);
rsm_status rsm_validate_settings(const rsm_settings *s, size_t n_vertices, size_t n_triangles,
                                 size_t n_texels, size_t n_light_faces, char *error);

#endif
