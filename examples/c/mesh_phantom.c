/*
 * Meshes a phantom scan through the C API and writes the mesh.
 *
 *   mesh_phantom OUT.msh [SIZE [SEED]]
 *
 * Prints the counts, the region and tag tables' sizes and the stages as they end;
 * exits with the library's status on failure (the command line's exit codes).
 * Build: cc -std=c11 -Wall -Wextra -Werror mesh_phantom.c $(pkg-config --cflags --libs tomomesh)
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <tomomesh.h>

static bool print_stage(void *user_data, const char *stage, double fraction) {
    int *stages = user_data;
    ++*stages;
    printf("stage done: %s (%.0f %%)\n", stage, 100.0 * fraction);
    return true;
}

static int fail(const char *what, TomomeshStatus status, const char *message) {
    fprintf(stderr, "%s failed (%s): %s\n", what, tomomesh_status_name(status),
            message != NULL ? message : "no message");
    return (int)status;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s OUT.msh [SIZE [SEED]]\n", argv[0]);
        return 2;
    }
    const char *out_path = argv[1];
    size_t size = argc > 2 ? (size_t)strtoul(argv[2], NULL, 10) : 48;
    uint64_t seed = argc > 3 ? (uint64_t)strtoull(argv[3], NULL, 10) : 7;
    printf("tomomesh %s\n", tomomesh_version());

    TomomeshPhantom *phantom = NULL;
    TomomeshStatus status = tomomesh_phantom_generate(size, seed, false, &phantom);
    if (status != TOMOMESH_STATUS_OK) return fail("phantom", status, tomomesh_last_error());
    TomomeshVolume scan = tomomesh_phantom_volume(phantom);

    TomomeshJob *job = tomomesh_job_new();
    int stages = 0;
    tomomesh_job_set_progress(job, print_stage, &stages);
    /* A key that does not exist is refused with a message; the job is unchanged. */
    status = tomomesh_job_set(job, "labelling.no_such_key", "1");
    printf("bad key refused: %s\n", status == TOMOMESH_STATUS_PARAMETER ? "yes" : "no");
    status = tomomesh_job_set(job, "labelling.sieve_radius_mm", "1.5");
    if (status != TOMOMESH_STATUS_OK) return fail("set", status, tomomesh_job_last_error(job));

    TomomeshMesh *mesh = NULL;
    status = tomomesh_job_mesh_volume(job, &scan, &mesh);
    if (status != TOMOMESH_STATUS_OK) {
        int code = fail("mesh", status, tomomesh_job_last_error(job));
        tomomesh_job_free(job);
        tomomesh_phantom_free(phantom);
        return code;
    }
    TomomeshMeshView view;
    tomomesh_mesh_view(mesh, &view);
    const TomomeshName *regions = NULL;
    const TomomeshName *tags = NULL;
    size_t n_regions = tomomesh_mesh_regions(mesh, &regions);
    size_t n_tags = tomomesh_mesh_tags(mesh, &tags);
    printf("nodes: %zu\ntets: %zu\nfaces: %zu\nregions: %zu\ntags: %zu\nstages: %d\n", view.n_nodes,
           view.n_tets, view.n_faces, n_regions, n_tags, stages);
    printf("phantom particles above the sieve: %zu\n", tomomesh_phantom_particles(phantom, true));
    printf("first region: %d %s, top tag id: %d\n", regions[0].id, regions[0].name,
           tomomesh_mesh_tag_id(mesh, "top"));

    status = tomomesh_mesh_write(mesh, out_path, NULL);
    int code = status == TOMOMESH_STATUS_OK ? 0 : fail("write", status, tomomesh_mesh_last_error(mesh));
    if (code == 0) printf("wrote %s\n", out_path);
    tomomesh_mesh_free(mesh);
    tomomesh_job_free(job);
    tomomesh_phantom_free(phantom);
    return code;
}
