/* A power cut, simulated (LD_PRELOAD; used only by tests/service/fault_test.cpp, docs/reliability.md).

   For the files under $MOURA_POWERCUT_DIR, the shim keeps in $MOURA_POWERCUT_SHADOW what a disk would
   hold after a power cut: what was synced, and nothing else. It sees the program's own calls of the C
   library (open, write, pwrite, writev, ftruncate, fsync, fdatasync, rename, unlink, close), SQLite's
   included, and models the file system strictly:
   - a file's data are durable at fsync/fdatasync of that file: the bytes written since its last sync
     are copied from the file into the shadow then;
   - a name (a file made, renamed or deleted) is durable at fsync of its folder: the folder's names are
     taken then (a new name whose file was never synced is an empty file);
   - folders themselves (mkdir) count as durable at once, and SQLite's *-shm files are left out (SQLite
     makes them again).
   The shadow holds one file per inode (.inodes/<dev>-<ino>) and the durable names as hard links to
   them, so that a rename or a deletion that was not synced leaves the old name with the old data.

   $MOURA_POWERCUT_AT=N cuts the power at the N-th call that changes a watched file (before it runs):
   the process kills itself with SIGKILL, and the shadow is what the disk holds. With
   $MOURA_POWERCUT_TORN=1, the cut also keeps the first whole pages of what each file had written
   since its last sync, up to half of it (the part the kernel's write-back could have flushed): a
   line cut short. $MOURA_POWERCUT_AT_EXIT=1 cuts at the end of the process instead. Without a cut,
   the count of calls goes to $MOURA_POWERCUT_COUNT (a file) at exit.

   Built without sanitizers (tests/CMakeLists.txt): a sanitized `moura` runs it with
   ASAN_OPTIONS=verify_asan_link_order=0, and the shim's calls go on to ASan's interceptors. */
#define _GNU_SOURCE
#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <unistd.h>

#define MAX_FD 4096
#define MAX_DIRTY 512
#define PAGE 4096

enum { NOT_WATCHED = 0, WATCHED_FILE = 1, WATCHED_DIR = 2 };

struct dirty {
  int used;
  dev_t dev;
  ino_t ino;
  off_t lo, hi;
  char path[PATH_MAX]; /* a name of the file (for the torn cut) */
};

static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
static int active;
static char root[PATH_MAX], shadow[PATH_MAX];
static size_t root_len;
static long long cut_at = -1, ops;
static int torn, cut_at_exit;
static unsigned char watched[MAX_FD];
static struct dirty dirt[MAX_DIRTY];

static int (*real_open)(const char*, int, ...);
static int (*real_openat)(int, const char*, int, ...);
static int (*real_close)(int);
static ssize_t (*real_write)(int, const void*, size_t);
static ssize_t (*real_pwrite)(int, const void*, size_t, off_t);
static ssize_t (*real_writev)(int, const struct iovec*, int);
static int (*real_ftruncate)(int, off_t);
static int (*real_fsync)(int);
static int (*real_fdatasync)(int);
static int (*real_rename)(const char*, const char*);
static int (*real_unlink)(const char*);

static void resolve(void) {
  if (real_write) return;
  real_open = (int (*)(const char*, int, ...))dlsym(RTLD_NEXT, "open");
  real_openat = (int (*)(int, const char*, int, ...))dlsym(RTLD_NEXT, "openat");
  real_close = (int (*)(int))dlsym(RTLD_NEXT, "close");
  real_pwrite = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite");
  real_writev = (ssize_t(*)(int, const struct iovec*, int))dlsym(RTLD_NEXT, "writev");
  real_ftruncate = (int (*)(int, off_t))dlsym(RTLD_NEXT, "ftruncate");
  real_fsync = (int (*)(int))dlsym(RTLD_NEXT, "fsync");
  real_fdatasync = (int (*)(int))dlsym(RTLD_NEXT, "fdatasync");
  real_rename = (int (*)(const char*, const char*))dlsym(RTLD_NEXT, "rename");
  real_unlink = (int (*)(const char*))dlsym(RTLD_NEXT, "unlink");
  real_write = (ssize_t(*)(int, const void*, size_t))dlsym(RTLD_NEXT, "write");
}

static void die(const char* what) {
  char msg[PATH_MAX + 64];
  const int n = snprintf(msg, sizeof msg, "powercut: %s: %s\n", what, strerror(errno));
  if (n > 0) real_write(2, msg, (size_t)n);
  abort();
}

/* A path into a PATH_MAX buffer; a path that would not fit is a failure of the shim, never a
   silently shortened name that points at another file. */
__attribute__((format(printf, 2, 3))) static void path_printf(char* out, const char* format, ...) {
  va_list args;
  va_start(args, format);
  const int n = vsnprintf(out, PATH_MAX, format, args);
  va_end(args);
  if (n < 0 || n >= PATH_MAX) {
    errno = ENAMETOOLONG;
    die(format);
  }
}

static int under_root(const char* path) {
  return active && strncmp(path, root, root_len) == 0 && (path[root_len] == '/' || path[root_len] == 0);
}

static int ends_with(const char* s, const char* suffix) {
  const size_t a = strlen(s), b = strlen(suffix);
  return a >= b && strcmp(s + a - b, suffix) == 0;
}

static void absolute(int dirfd, const char* path, char* out) {
  if (path[0] == '/') {
    path_printf(out, "%s", path);
    return;
  }
  char base[PATH_MAX] = "";
  if (dirfd == AT_FDCWD) {
    if (!getcwd(base, sizeof base)) base[0] = 0;
  } else {
    char link[64];
    snprintf(link, sizeof link, "/proc/self/fd/%d", dirfd);
    const ssize_t n = readlink(link, base, sizeof base - 1);
    base[n > 0 ? n : 0] = 0;
  }
  path_printf(out, "%s/%s", base, path);
}

static void inode_path(dev_t dev, ino_t ino, char* out) {
  path_printf(out, "%s/.inodes/%llx-%llx", shadow, (unsigned long long)dev, (unsigned long long)ino);
}

static void shadow_of(const char* real, char* out) {
  path_printf(out, "%s%s", shadow, real + root_len);
}

static struct dirty* dirty_of(dev_t dev, ino_t ino, int make) {
  struct dirty* free_slot = NULL;
  for (int i = 0; i < MAX_DIRTY; ++i) {
    if (dirt[i].used && dirt[i].dev == dev && dirt[i].ino == ino) return &dirt[i];
    if (!dirt[i].used && !free_slot) free_slot = &dirt[i];
  }
  if (!make) return NULL;
  if (!free_slot) die("too many files written and not synced");
  memset(free_slot, 0, sizeof *free_slot);
  free_slot->used = 1;
  free_slot->dev = dev;
  free_slot->ino = ino;
  free_slot->lo = -1;
  return free_slot;
}

/* Copies [lo, hi) of the open file `fd` into the shadow of its inode; `size`, when >= 0, is the size the
   shadow gets. */
static void copy_range(int fd, const struct stat* st, off_t lo, off_t hi, off_t size) {
  char ip[PATH_MAX];
  inode_path(st->st_dev, st->st_ino, ip);
  const int out = real_open(ip, O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
  if (out < 0) die(ip);
  char buf[65536];
  for (off_t at = lo; at < hi;) {
    const size_t want = (size_t)(hi - at) < sizeof buf ? (size_t)(hi - at) : sizeof buf;
    const ssize_t n = pread(fd, buf, want, at);
    if (n < 0) die("pread");
    if (n == 0) break;
    if (real_pwrite(out, buf, (size_t)n, at) != n) die(ip);
    at += n;
  }
  if (size >= 0 && real_ftruncate(out, size) != 0) die(ip);
  real_close(out);
}

/* fsync of a file: the bytes written since its last sync are durable. */
static void sync_file(int fd) {
  struct stat st;
  if (fstat(fd, &st) != 0) return;
  struct dirty* d = dirty_of(st.st_dev, st.st_ino, 0);
  char ip[PATH_MAX];
  inode_path(st.st_dev, st.st_ino, ip);
  struct stat sst;
  const int exists = stat(ip, &sst) == 0;
  if (!d && exists && sst.st_size == st.st_size) return;
  const off_t lo = d && d->lo >= 0 ? d->lo : 0, hi = d ? d->hi : st.st_size;
  /* The program's descriptor may be write-only: the file is read through a descriptor of its own. */
  char link[64];
  snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const int in = real_open(link, O_RDONLY | O_CLOEXEC);
  if (in < 0) die(link);
  copy_range(in, &st, exists ? lo : 0, exists ? (hi < st.st_size ? hi : st.st_size) : st.st_size, st.st_size);
  real_close(in);
  if (d) d->used = 0;
}

/* fsync of a folder: its names now are the durable ones. */
static void sync_folder(const char* real_dir) {
  char sdir[PATH_MAX];
  shadow_of(real_dir, sdir);
  mkdir(sdir, 0755);
  DIR* dir = opendir(real_dir);
  if (!dir) return;
  for (struct dirent* e; (e = readdir(dir));) {
    if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..") || ends_with(e->d_name, "-shm")) continue;
    char rp[PATH_MAX], sp[PATH_MAX], ip[PATH_MAX];
    path_printf(rp, "%s/%s", real_dir, e->d_name);
    path_printf(sp, "%s/%s", sdir, e->d_name);
    struct stat st;
    if (lstat(rp, &st) != 0) continue;
    if (S_ISDIR(st.st_mode)) {
      mkdir(sp, 0755);
      continue;
    }
    if (!S_ISREG(st.st_mode)) continue;
    inode_path(st.st_dev, st.st_ino, ip);
    struct stat ist, sst;
    if (stat(ip, &ist) != 0) { /* a file never synced: its name over no data */
      const int fd = real_open(ip, O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
      if (fd < 0) die(ip);
      real_close(fd);
      stat(ip, &ist);
    }
    if (lstat(sp, &sst) == 0 && sst.st_ino == ist.st_ino) continue;
    real_unlink(sp);
    if (link(ip, sp) != 0) die(sp);
  }
  closedir(dir);
  /* Names gone from the folder. */
  dir = opendir(sdir);
  if (!dir) return;
  for (struct dirent* e; (e = readdir(dir));) {
    if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
    char rp[PATH_MAX], sp[PATH_MAX];
    path_printf(rp, "%s/%s", real_dir, e->d_name);
    path_printf(sp, "%s/%s", sdir, e->d_name);
    struct stat st, sst;
    if (lstat(sp, &sst) == 0 && S_ISREG(sst.st_mode) && lstat(rp, &st) != 0) real_unlink(sp);
  }
  closedir(dir);
}

/* The torn part of a cut: the first whole pages of each file's unsynced writes, up to half of them. */
static void keep_torn_pages(void) {
  for (int i = 0; i < MAX_DIRTY; ++i) {
    struct dirty* d = &dirt[i];
    if (!d->used || d->lo < 0 || !d->path[0]) continue;
    const off_t end = ((d->lo + (d->hi - d->lo) / 2) / PAGE) * PAGE;
    if (end <= d->lo) continue;
    const int fd = real_open(d->path, O_RDONLY | O_CLOEXEC);
    if (fd < 0) continue;
    struct stat st, ist;
    char ip[PATH_MAX];
    inode_path(d->dev, d->ino, ip);
    if (fstat(fd, &st) == 0 && st.st_ino == d->ino && stat(ip, &ist) == 0) {
      const off_t size = ist.st_size > end ? ist.st_size : end;
      copy_range(fd, &st, d->lo, end, size);
    }
    real_close(fd);
  }
}

static void cut(void) {
  if (torn) keep_torn_pages();
  kill(getpid(), SIGKILL);
  for (;;)
    pause();
}

/* A call that changes a watched file: the cut comes before it when its number is up. */
static void count_op(void) {
  if (++ops == cut_at) cut();
}

static void watch(int fd, const char* path, int flags) {
  if (fd < 0 || fd >= MAX_FD || !active) return;
  __atomic_store_n(&watched[fd], NOT_WATCHED, __ATOMIC_RELAXED);
  char abs[PATH_MAX];
  absolute(AT_FDCWD, path, abs);
  if (!under_root(abs) || ends_with(abs, "-shm")) return;
  struct stat st;
  if (fstat(fd, &st) != 0) return;
  if (S_ISDIR(st.st_mode)) {
    __atomic_store_n(&watched[fd], WATCHED_DIR, __ATOMIC_RELAXED);
    return;
  }
  if (!S_ISREG(st.st_mode)) return;
  __atomic_store_n(&watched[fd], WATCHED_FILE, __ATOMIC_RELAXED);
  if (flags & O_TRUNC) {
    struct dirty* d = dirty_of(st.st_dev, st.st_ino, 1);
    d->lo = 0;
    if (d->hi < 0) d->hi = 0;
    snprintf(d->path, sizeof d->path, "%s", abs);
  }
}

static int is_watched(int fd) {
  return active && fd >= 0 && fd < MAX_FD && __atomic_load_n(&watched[fd], __ATOMIC_RELAXED) != NOT_WATCHED;
}

static void mark(int fd, off_t lo, off_t hi) {
  struct stat st;
  if (fstat(fd, &st) != 0) return;
  struct dirty* d = dirty_of(st.st_dev, st.st_ino, 1);
  if (d->lo < 0 || lo < d->lo) d->lo = lo;
  if (hi > d->hi) d->hi = hi;
  if (!d->path[0]) {
    char link[64];
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    const ssize_t n = readlink(link, d->path, sizeof d->path - 1);
    d->path[n > 0 ? n : 0] = 0;
  }
}

/* A file made anew may reuse the inode number of one deleted: its shadow starts empty, and the durable
   names of the old one keep the old data (their own links). */
static void new_inode(int fd) {
  struct stat st;
  if (fd < 0 || fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return;
  char ip[PATH_MAX];
  inode_path(st.st_dev, st.st_ino, ip);
  real_unlink(ip);
  struct dirty* d = dirty_of(st.st_dev, st.st_ino, 0);
  if (d) d->used = 0;
}

static int do_open(int dirfd, const char* path, int flags, mode_t mode) {
  resolve();
  char abs[PATH_MAX];
  int watch_it = 0, made = 0;
  if (active) {
    absolute(dirfd, path, abs);
    watch_it = under_root(abs);
  }
  if (watch_it) {
    pthread_mutex_lock(&mu);
    struct stat st;
    made = (flags & O_CREAT) && stat(abs, &st) != 0;
    if (made || (flags & O_TRUNC)) count_op();
  }
  const int fd = dirfd == AT_FDCWD ? real_open(path, flags, mode) : real_openat(dirfd, path, flags, mode);
  if (watch_it) {
    if (made) new_inode(fd);
    watch(fd, abs, flags);
    pthread_mutex_unlock(&mu);
  }
  return fd;
}

int open(const char* path, int flags, ...) {
  mode_t mode = 0;
  if (flags & (O_CREAT | O_TMPFILE)) {
    va_list ap;
    va_start(ap, flags);
    mode = (mode_t)va_arg(ap, int);
    va_end(ap);
  }
  return do_open(AT_FDCWD, path, flags, mode);
}
int open64(const char* path, int flags, ...) __attribute__((alias("open")));

int openat(int dirfd, const char* path, int flags, ...) {
  mode_t mode = 0;
  if (flags & (O_CREAT | O_TMPFILE)) {
    va_list ap;
    va_start(ap, flags);
    mode = (mode_t)va_arg(ap, int);
    va_end(ap);
  }
  return do_open(dirfd, path, flags, mode);
}
int openat64(int dirfd, const char* path, int flags, ...) __attribute__((alias("openat")));

int creat(const char* path, mode_t mode) {
  return do_open(AT_FDCWD, path, O_CREAT | O_WRONLY | O_TRUNC, mode);
}
int creat64(const char* path, mode_t mode) __attribute__((alias("creat")));

int close(int fd) {
  resolve();
  if (is_watched(fd)) __atomic_store_n(&watched[fd], NOT_WATCHED, __ATOMIC_RELAXED);
  return real_close(fd);
}

ssize_t write(int fd, const void* buf, size_t n) {
  resolve();
  if (!is_watched(fd)) return real_write(fd, buf, n);
  pthread_mutex_lock(&mu);
  count_op();
  const ssize_t r = real_write(fd, buf, n);
  if (r > 0) {
    const off_t end = lseek(fd, 0, SEEK_CUR);
    if (end >= 0) mark(fd, end - r, end);
  }
  pthread_mutex_unlock(&mu);
  return r;
}

ssize_t writev(int fd, const struct iovec* iov, int count) {
  resolve();
  if (!is_watched(fd)) return real_writev(fd, iov, count);
  pthread_mutex_lock(&mu);
  count_op();
  const ssize_t r = real_writev(fd, iov, count);
  if (r > 0) {
    const off_t end = lseek(fd, 0, SEEK_CUR);
    if (end >= 0) mark(fd, end - r, end);
  }
  pthread_mutex_unlock(&mu);
  return r;
}

ssize_t pwrite(int fd, const void* buf, size_t n, off_t at) {
  resolve();
  if (!is_watched(fd)) return real_pwrite(fd, buf, n, at);
  pthread_mutex_lock(&mu);
  count_op();
  const ssize_t r = real_pwrite(fd, buf, n, at);
  if (r > 0) mark(fd, at, at + r);
  pthread_mutex_unlock(&mu);
  return r;
}
ssize_t pwrite64(int fd, const void* buf, size_t n, off_t at) __attribute__((alias("pwrite")));

int ftruncate(int fd, off_t len) {
  resolve();
  if (!is_watched(fd)) return real_ftruncate(fd, len);
  pthread_mutex_lock(&mu);
  count_op();
  const int r = real_ftruncate(fd, len);
  if (r == 0) mark(fd, len, len);
  pthread_mutex_unlock(&mu);
  return r;
}
int ftruncate64(int fd, off_t len) __attribute__((alias("ftruncate")));

static int do_sync(int fd, int data_only) {
  resolve();
  if (!is_watched(fd)) return data_only ? real_fdatasync(fd) : real_fsync(fd);
  pthread_mutex_lock(&mu);
  count_op();
  const int r = data_only ? real_fdatasync(fd) : real_fsync(fd);
  if (r == 0) {
    if (watched[fd] == WATCHED_FILE) {
      sync_file(fd);
    } else {
      char link[64], dir[PATH_MAX];
      snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
      const ssize_t n = readlink(link, dir, sizeof dir - 1);
      dir[n > 0 ? n : 0] = 0;
      if (under_root(dir)) sync_folder(dir);
    }
  }
  pthread_mutex_unlock(&mu);
  return r;
}

int fsync(int fd) {
  return do_sync(fd, 0);
}
int fdatasync(int fd) {
  return do_sync(fd, 1);
}

int rename(const char* from, const char* to) {
  resolve();
  char a[PATH_MAX];
  absolute(AT_FDCWD, to, a);
  const int watch_it = under_root(a);
  if (watch_it) {
    pthread_mutex_lock(&mu);
    count_op();
  }
  const int r = real_rename(from, to);
  if (watch_it) pthread_mutex_unlock(&mu);
  return r;
}

int unlink(const char* path) {
  resolve();
  char a[PATH_MAX];
  absolute(AT_FDCWD, path, a);
  const int watch_it = under_root(a);
  if (watch_it) {
    pthread_mutex_lock(&mu);
    count_op();
  }
  const int r = real_unlink(path);
  if (watch_it) pthread_mutex_unlock(&mu);
  return r;
}

/* At start the folder as it is counts as durable: each file copied to its inode's shadow, each name
   linked. */
static void copy_tree(const char* real_dir) {
  char sdir[PATH_MAX];
  shadow_of(real_dir, sdir);
  mkdir(sdir, 0755);
  DIR* dir = opendir(real_dir);
  if (!dir) return;
  for (struct dirent* e; (e = readdir(dir));) {
    if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..") || ends_with(e->d_name, "-shm")) continue;
    char rp[PATH_MAX];
    path_printf(rp, "%s/%s", real_dir, e->d_name);
    struct stat st;
    if (lstat(rp, &st) != 0) continue;
    if (S_ISDIR(st.st_mode)) {
      copy_tree(rp);
      continue;
    }
    if (!S_ISREG(st.st_mode)) continue;
    const int fd = real_open(rp, O_RDONLY | O_CLOEXEC);
    if (fd < 0) continue;
    copy_range(fd, &st, 0, st.st_size, st.st_size);
    real_close(fd);
  }
  closedir(dir);
  sync_folder(real_dir);
}

__attribute__((constructor)) static void powercut_init(void) {
  resolve();
  const char* r = getenv("MOURA_POWERCUT_DIR");
  const char* s = getenv("MOURA_POWERCUT_SHADOW");
  if (!r || !s || !*r || !*s) return;
  path_printf(root, "%s", r);
  path_printf(shadow, "%s", s);
  root_len = strlen(root);
  while (root_len > 1 && root[root_len - 1] == '/')
    root[--root_len] = 0;
  const char* at = getenv("MOURA_POWERCUT_AT");
  if (at && *at) cut_at = atoll(at);
  torn = getenv("MOURA_POWERCUT_TORN") && atoi(getenv("MOURA_POWERCUT_TORN")) != 0;
  cut_at_exit = getenv("MOURA_POWERCUT_AT_EXIT") && atoi(getenv("MOURA_POWERCUT_AT_EXIT")) != 0;
  mkdir(shadow, 0755);
  char inodes[PATH_MAX];
  path_printf(inodes, "%s/.inodes", shadow);
  mkdir(inodes, 0755);
  active = 1;
  copy_tree(root);
}

__attribute__((destructor)) static void powercut_exit(void) {
  if (!active) return;
  pthread_mutex_lock(&mu);
  if (cut_at_exit) cut();
  const char* count = getenv("MOURA_POWERCUT_COUNT");
  if (count && *count) {
    FILE* f = fopen(count, "w");
    if (f) {
      fprintf(f, "%lld\n", ops);
      fclose(f);
    }
  }
  active = 0;
  pthread_mutex_unlock(&mu);
}
