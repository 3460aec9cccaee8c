/* Minimal C user of libvxs: loads a model file, builds a policy in a malloc'd workspace and
 * steps it on a few synthetic scans (a 720-beam scanner in a round room of 2 m radius,
 * seen from the odometry pose), printing the commands. docs/deployment.md, "From C".
 *
 *   drive MODEL.vxs */
#include <stdio.h>
#include <stdlib.h>

#include "vxs.h"

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s MODEL.vxs\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "rb");
    if (!f) {
        perror(argv[1]);
        return 1;
    }
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    rewind(f);
    /* malloc's alignment satisfies VXS_MODEL_ALIGN and VXS_WORKSPACE_ALIGN. The model bytes
     * are read in place by the policy: keep them until the policy is no longer used. */
    uint8_t *model = malloc((size_t)len);
    if (!model || fread(model, 1, (size_t)len, f) != (size_t)len) {
        fprintf(stderr, "%s: cannot read\n", argv[1]);
        return 1;
    }
    fclose(f);

    size_t bytes = 0;
    vxs_status s = vxs_workspace_bytes(model, (size_t)len, &bytes);
    if (s != VXS_OK) {
        fprintf(stderr, "%s: %s\n", argv[1], vxs_status_str(s));
        return 1;
    }
    void *workspace = malloc(bytes);
    vxs_policy *policy = NULL;
    s = vxs_policy_init(model, (size_t)len, workspace, bytes, &policy);
    if (s != VXS_OK) {
        fprintf(stderr, "vxs_policy_init: %s\n", vxs_status_str(s));
        return 1;
    }
    printf("workspace %zu bytes\n", bytes);

    float ranges[720];
    int failed = 0;
    for (int t = 0; t < 5; t++) {
        for (int i = 0; i < 720; i++) ranges[i] = (i % 90 == 0) ? 1.0f / 0.0f : 2.0f; /* +inf: no return */
        vxs_laser_scan scan = {ranges, 720, -3.14159265f, 0.00872664626f, 0.1f, 12.0f};
        vxs_pose2d odom = {0.1f * (float)t, 0.0f, 0.0f};
        vxs_action cmd;
        s = vxs_policy_step(policy, &scan, &odom, &cmd); /* scan-only models ignore odom */
        if (s != VXS_OK) {
            fprintf(stderr, "step %d: %s\n", t, vxs_status_str(s));
            failed = 1;
        }
        printf("step %d: v = %.4f m/s, w = %.4f rad/s\n", t, cmd.v, cmd.w); /* {0, 0} on error */
    }
    vxs_policy_reset(policy); /* a new episode */
    free(workspace);           /* no destroy function: the policy lives in the workspace */
    free(model);
    return failed;
}
