/* Streams keypoint frames from a file through the DiverLink engine and prints every decision as one
 * JSON line; tests/c_abi/c_program.rs compiles it with cc and compares its output with the Rust
 * engine's.
 *
 *   decide BUNDLE_DIR FRAMES.f32 PRESENCE.u8 FRAME_LEN FPS
 *
 * FRAMES.f32: frames of FRAME_LEN float32 values back to back; PRESENCE.u8: 3 bytes per frame (pose, left
 * hand, right hand; 0 = missing). BUNDLE_DIR "-" uses the default bundle. After the frames it pushes one
 * frame of the wrong length and prints the error the library reports. Exit status 0 unless a call that
 * should succeed fails. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "diverlink.h"

static void print_decision(const DlDecision *d) {
    printf("{\"gesture\":\"%s\",\"confidence\":%.9g,\"t\":%.17g,\"sttr\":[\"%s\",%.9g],\"mlp\":[\"%s\",%.9g],"
           "\"weights\":[%.9g,%.9g],\"frames\":[%llu,%llu],\"fired\":%s,\"stalled\":%s}\n",
           dl_gesture_name(d->gesture), d->confidence, d->t, dl_gesture_name(d->sttr_gesture),
           d->sttr_probability, dl_gesture_name(d->mlp_gesture), d->mlp_probability, d->sttr_weight,
           d->mlp_weight, (unsigned long long)d->frames_first, (unsigned long long)d->frames_end,
           d->fired ? "true" : "false", d->stalled ? "true" : "false");
}

static void *read_all(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        perror(path);
        return NULL;
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *buf = malloc(n > 0 ? (size_t)n : 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    *size = (size_t)n;
    return buf;
}

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: %s BUNDLE_DIR FRAMES.f32 PRESENCE.u8 FRAME_LEN FPS\n", argv[0]);
        return 2;
    }
    size_t frame_len = strtoul(argv[4], NULL, 10);
    double fps = strtod(argv[5], NULL);
    size_t value_bytes, presence_bytes;
    float *values = read_all(argv[2], &value_bytes);
    unsigned char *presence = read_all(argv[3], &presence_bytes);
    if (!values || !presence || frame_len == 0) {
        return 2;
    }
    size_t frames = value_bytes / sizeof(float) / frame_len;
    if (presence_bytes != 3 * frames) {
        fprintf(stderr, "%s: expected %zu bytes\n", argv[3], 3 * frames);
        return 2;
    }

    DlEngine *engine = NULL;
    const char *bundle = strcmp(argv[1], "-") == 0 ? NULL : argv[1];
    if (dl_engine_open(bundle, NULL, &engine) != DL_OK) {
        fprintf(stderr, "dl_engine_open: %s\n", dl_last_error());
        return 1;
    }
    for (size_t i = 0; i < frames; i++) {
        bool flags[3] = {presence[3 * i] != 0, presence[3 * i + 1] != 0, presence[3 * i + 2] != 0};
        DlDecision d;
        bool decided = false;
        DlStatus s = dl_engine_push(engine, values + i * frame_len, frame_len, flags, (double)i / fps, &d, &decided);
        if (s != DL_OK) {
            fprintf(stderr, "dl_engine_push (frame %zu): %s\n", i, dl_last_error());
            dl_engine_free(engine);
            return 1;
        }
        if (decided) {
            print_decision(&d);
        }
    }

    /* A frame of the wrong length: an error code and the library's message, the engine unharmed. */
    DlDecision d;
    bool decided = true;
    DlStatus s = dl_engine_push(engine, values, 100, NULL, (double)frames / fps, &d, &decided);
    printf("{\"error\":%d,\"decided\":%s,\"message\":\"%s\"}\n", (int)s, decided ? "true" : "false",
           dl_last_error());
    dl_engine_free(engine);
    free(values);
    free(presence);
    return 0;
}
