/*
 * fsfault: file-system faults at the system call, for tricald's tests (LD_PRELOAD).
 *
 * Below the journal, where a real disk fails: the Nth fsync/fdatasync of a file named
 * FSFAULT_PATH (its base name) fails with EIO after the file has been cut back to the length
 * its last successful fsync covered (the kernel may drop the dirty pages of a failed
 * writeback: what was written since is gone); or the Nth write(2) to it writes half of its
 * buffer and fails with EIO (a torn line on the disk).
 *
 *   FSFAULT_PATH   base name of the file (readings.csv, events.jsonl)
 *   FSFAULT_MODE   fsync-eio (default) or torn-write
 *   FSFAULT_AFTER  which call fails (1 = the first), counted per mode over every matching file
 *   FSFAULT_TIMES  how many consecutive calls from there fail (default 1)
 *   FSFAULT_LOG    a file each injection is reported to, one line each
 *
 * Nothing is injected without FSFAULT_PATH. Built by the tests with
 * `gcc -shared -fPIC -O2 -o fsfault.so fsfault.c -ldl -lpthread`.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define MAX_FILES 16

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static ssize_t (*real_write)(int, const void *, size_t);
static int (*real_fsync)(int);
static int (*real_fdatasync)(int);
static const char *target;
static int torn_mode;
static long after = 1, times = 1, calls, injected;
static const char *log_path;
static struct {
    char path[4096];
    off_t synced;
} files[MAX_FILES];
static int file_count;

static void init(void) {
    if (real_write) return;
    real_write = dlsym(RTLD_NEXT, "write");
    real_fsync = dlsym(RTLD_NEXT, "fsync");
    real_fdatasync = dlsym(RTLD_NEXT, "fdatasync");
    target = getenv("FSFAULT_PATH");
    const char *mode = getenv("FSFAULT_MODE");
    torn_mode = mode && strcmp(mode, "torn-write") == 0;
    if (getenv("FSFAULT_AFTER")) after = atol(getenv("FSFAULT_AFTER"));
    if (getenv("FSFAULT_TIMES")) times = atol(getenv("FSFAULT_TIMES"));
    log_path = getenv("FSFAULT_LOG");
}

/* The descriptor's path when its base name is the target's, else 0. */
static int target_path(int fd, char *path, size_t size) {
    if (!target || fd < 0) return 0;
    char link[64];
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    ssize_t n = readlink(link, path, size - 1);
    if (n <= 0) return 0;
    path[n] = 0;
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    return strcmp(base, target) == 0;
}

/* The file's entry, made with its current length as synced when first seen. Locked. */
static int entry(int fd, const char *path) {
    for (int i = 0; i < file_count; i++)
        if (strcmp(files[i].path, path) == 0) return i;
    if (file_count == MAX_FILES) return -1;
    struct stat st;
    if (fstat(fd, &st) != 0) return -1;
    snprintf(files[file_count].path, sizeof files[file_count].path, "%s", path);
    files[file_count].synced = st.st_size;
    return file_count++;
}

static void report(const char *what, const char *path, long a, long b) {
    if (!log_path) return;
    int fd = open(log_path, O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd < 0) return;
    char line[4400];
    int n = snprintf(line, sizeof line, "%s %s %ld %ld\n", what, path, a, b);
    if (n > 0) real_write(fd, line, (size_t)n);
    close(fd);
}

/* Whether this call is one to fail (counts it). Locked. */
static int due(void) {
    calls++;
    if (calls >= after && injected < times) {
        injected++;
        return 1;
    }
    return 0;
}

static int sync_with(int (*real)(int), int fd) {
    init();
    char path[4096];
    if (torn_mode || !target_path(fd, path, sizeof path)) return real(fd);
    pthread_mutex_lock(&lock);
    int i = entry(fd, path);
    if (i >= 0 && due()) {
        struct stat st;
        long before = fstat(fd, &st) == 0 ? (long)st.st_size : -1;
        off_t synced = files[i].synced;
        pthread_mutex_unlock(&lock);
        /* The dirty pages are dropped: the file is what the last good fsync made it. */
        if (ftruncate(fd, synced) != 0) {
            /* A read-only descriptor (fdatasync through File::open): through the path. */
            truncate(path, synced);
        }
        report("fsync-eio", path, before, (long)synced);
        errno = EIO;
        return -1;
    }
    pthread_mutex_unlock(&lock);
    int r = real(fd);
    if (r == 0) {
        struct stat st;
        pthread_mutex_lock(&lock);
        if (i >= 0 && fstat(fd, &st) == 0) files[i].synced = st.st_size;
        pthread_mutex_unlock(&lock);
    }
    return r;
}

int fsync(int fd) {
    init();
    return sync_with(real_fsync, fd);
}

int fdatasync(int fd) {
    init();
    return sync_with(real_fdatasync, fd);
}

ssize_t write(int fd, const void *buf, size_t count) {
    init();
    char path[4096];
    if (!torn_mode || count < 2 || !target_path(fd, path, sizeof path))
        return real_write(fd, buf, count);
    pthread_mutex_lock(&lock);
    int i = entry(fd, path);
    int fail = i >= 0 && due();
    pthread_mutex_unlock(&lock);
    if (!fail) return real_write(fd, buf, count);
    ssize_t half = real_write(fd, buf, count / 2);
    report("torn-write", path, (long)count, (long)half);
    errno = EIO;
    return -1;
}
