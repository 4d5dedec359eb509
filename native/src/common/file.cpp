// SPDX-License-Identifier: GPL-3.0-or-later
#include "common/file.hpp"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>

#include "verdant/common/errors.hpp"

namespace verdant::detail {

std::string errno_text(int error) { return std::strerror(error); }

MappedFile::MappedFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int error = errno;
    throw IoError("cannot open '" + path + "': " + errno_text(error));
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int error = errno;
    ::close(fd);
    throw IoError("cannot read '" + path + "': " + errno_text(error));
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    throw IoError("'" + path + "' is a directory; give the path of a file");
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    throw IoError("'" + path + "' is not a regular file; give the path of a file on disk");
  }
  size_ = static_cast<std::size_t>(st.st_size);
  constexpr std::size_t kReadLimit = std::size_t{1} << 30;
  if (size_ > 0 && size_ <= kReadLimit) {
    // read() into a huge-page buffer: on virtual machines this beats a mapping, whose page
    // table entries are filled one 4 KiB page at a time.
    buffer_.resize(size_);
    std::size_t done = 0;
    while (done < size_) {
      const ssize_t got = ::read(fd, buffer_.data() + done, size_ - done);
      if (got < 0 && errno == EINTR) continue;
      if (got <= 0) {
        const int error = got < 0 ? errno : EIO;
        ::close(fd);
        throw IoError("cannot read '" + path + "': " + errno_text(error));
      }
      done += static_cast<std::size_t>(got);
    }
    data_ = buffer_.data();
  } else if (size_ > 0) {
    void* map = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
    if (map == MAP_FAILED) {
      const int error = errno;
      ::close(fd);
      throw IoError("cannot map '" + path + "' into memory: " + errno_text(error));
    }
    ::madvise(map, size_, MADV_SEQUENTIAL);
    data_ = static_cast<const char*>(map);
    mapped_ = true;
  }
  ::close(fd);
}

MappedFile::~MappedFile() {
  if (mapped_) ::munmap(const_cast<char*>(data_), size_);
}

namespace {
std::atomic<unsigned> g_temp_counter{0};

std::string directory_of(const std::string& path) {
  const auto slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}
}  // namespace

AtomicFile::AtomicFile(const std::string& path) : path_(path) {
  if (path.empty()) throw std::invalid_argument("output path is empty; give a file name");
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
    throw IoError("cannot write '" + path + "': it is a directory; give a file name");
  }
  const std::string dir = directory_of(path);
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    throw IoError("cannot write '" + path + "': the directory '" + dir +
                  "' does not exist; create it first");
  }
  const auto slash = path.find_last_of('/');
  const std::string name = slash == std::string::npos ? path : path.substr(slash + 1);
  temp_path_ = (dir == "/" ? std::string() : dir) + "/." + name + ".tmp-" +
               std::to_string(::getpid()) + "-" + std::to_string(g_temp_counter++);
  file_ = std::fopen(temp_path_.c_str(), "wb");
  if (file_ == nullptr) {
    const int error = errno;
    throw IoError("cannot write '" + path + "': " + errno_text(error));
  }
  // Large sequential writes; a bigger stdio buffer halves the syscalls.
  std::setvbuf(file_, nullptr, _IOFBF, 1 << 20);
}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    if (file_ != nullptr) std::fclose(file_);
    ::unlink(temp_path_.c_str());
  }
}

void AtomicFile::fail(const std::string& what) {
  const int error = errno;
  std::fclose(file_);
  file_ = nullptr;
  ::unlink(temp_path_.c_str());
  committed_ = true;  // nothing left to clean up
  throw IoError("cannot write '" + path_ + "': " + what + ": " + errno_text(error));
}

void AtomicFile::write(const void* data, std::size_t size) {
  if (file_ == nullptr) throw std::logic_error("AtomicFile::write after commit");
  if (size > 0 && std::fwrite(data, 1, size, file_) != size) fail("write failed");
}

void AtomicFile::commit() {
  if (file_ == nullptr) throw std::logic_error("AtomicFile::commit called twice");
  if (std::fflush(file_) != 0) fail("flush failed");
  if (::fsync(::fileno(file_)) != 0) fail("sync failed");
  if (std::fclose(file_) != 0) {
    file_ = nullptr;
    fail("close failed");
  }
  file_ = nullptr;
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    const int error = errno;
    ::unlink(temp_path_.c_str());
    committed_ = true;
    throw IoError("cannot write '" + path_ + "': rename failed: " + errno_text(error));
  }
  committed_ = true;
}

}  // namespace verdant::detail
