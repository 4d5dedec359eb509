// SPDX-License-Identifier: GPL-3.0-or-later
// Image decoding through libpng, libjpeg-turbo and libtiff. Each library reports errors its own
// way (longjmp, callbacks); all of them end here as FormatError with the library's message.
#include "verdant/io/image.hpp"

#include <jpeglib.h>
#include <png.h>
#include <tiffio.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <limits>
#include <sstream>
#include <string_view>

#include "common/file.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::io {
namespace {

// Larger than any camera makes; refused before a hostile header makes us allocate gigabytes.
constexpr std::size_t kMaxPixels = std::size_t{1} << 28;

void check_size(std::size_t width, std::size_t height, const std::string& name) {
  if (width == 0 || height == 0 || width > 1 << 16 || height > 1 << 16 || width * height > kMaxPixels) {
    throw FormatError(name + ": implausible image size " + std::to_string(width) + " x " +
                      std::to_string(height));
  }
}

// ---- PNG -----------------------------------------------------------------------------------

struct PngReader {
  const std::uint8_t* data;
  std::size_t size;
  std::size_t pos = 0;
  std::string error;
};

Image decode_png(const std::uint8_t* data, std::size_t size, const std::string& name) {
  PngReader reader{data, size, 0, {}};
  png_structp png = png_create_read_struct(
      PNG_LIBPNG_VER_STRING, &reader,
      [](png_structp p, png_const_charp message) {
        static_cast<PngReader*>(png_get_error_ptr(p))->error = message;
        png_longjmp(p, 1);
      },
      [](png_structp, png_const_charp) {});  // warnings are not errors
  if (png == nullptr) throw Error("libpng could not start");
  png_infop info = png_create_info_struct(png);
  // Everything with a destructor lives before setjmp: a longjmp out of libpng skips destructors
  // of objects created after it.
  Image image;
  std::vector<png_bytep> rows;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    throw FormatError(name + ": not a valid PNG (" + reader.error + ")");
  }
  png_set_read_fn(png, &reader, [](png_structp p, png_bytep out, png_size_t n) {
    auto* r = static_cast<PngReader*>(png_get_io_ptr(p));
    if (r->pos + n > r->size) png_error(p, "the file ends inside the image data (truncated)");
    std::memcpy(out, r->data + r->pos, n);
    r->pos += n;
  });
  png_set_user_limits(png, 1 << 16, 1 << 16);
  png_read_info(png, info);
  const png_uint_32 width = png_get_image_width(png, info);
  const png_uint_32 height = png_get_image_height(png, info);
  check_size(width, height, name);
  const int color = png_get_color_type(png, info);
  int depth = png_get_bit_depth(png, info);
  if (color == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if (color == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (png_get_valid(png, info, PNG_INFO_tRNS)) png_set_tRNS_to_alpha(png);
  if (color == PNG_COLOR_TYPE_GRAY_ALPHA) png_set_strip_alpha(png);
  if (depth == 16) png_set_swap(png);  // PNG stores 16-bit samples big-endian
  png_read_update_info(png, info);
  depth = png_get_bit_depth(png, info);
  image.width = static_cast<int>(width);
  image.height = static_cast<int>(height);
  image.channels = png_get_channels(png, info);
  image.bits = depth == 16 ? 16 : 8;
  const std::size_t row_bytes = png_get_rowbytes(png, info);
  rows.resize(height);
  if (image.bits == 16) {
    image.data16.resize(image.pixels() * static_cast<std::size_t>(image.channels));
    for (png_uint_32 y = 0; y < height; ++y) {
      rows[y] = reinterpret_cast<png_bytep>(image.data16.data()) + y * row_bytes;
    }
  } else {
    image.data8.resize(image.pixels() * static_cast<std::size_t>(image.channels));
    for (png_uint_32 y = 0; y < height; ++y) rows[y] = image.data8.data() + y * row_bytes;
  }
  png_read_image(png, rows.data());
  png_destroy_read_struct(&png, &info, nullptr);
  return image;
}

// ---- JPEG ----------------------------------------------------------------------------------

struct JpegError {
  jpeg_error_mgr manager;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

Image decode_jpeg(const std::uint8_t* data, std::size_t size, const std::string& name) {
  jpeg_decompress_struct jpeg{};
  JpegError error{};
  jpeg.err = jpeg_std_error(&error.manager);
  error.manager.error_exit = [](j_common_ptr cinfo) {
    auto* e = reinterpret_cast<JpegError*>(cinfo->err);
    (*cinfo->err->format_message)(cinfo, e->message);
    std::longjmp(e->jump, 1);
  };
  error.manager.output_message = [](j_common_ptr) {};
  Image image;
  if (setjmp(error.jump)) {
    jpeg_destroy_decompress(&jpeg);
    throw FormatError(name + ": not a valid JPEG (" + std::string(error.message) + ")");
  }
  jpeg_create_decompress(&jpeg);
  jpeg_mem_src(&jpeg, data, static_cast<unsigned long>(size));
  jpeg_read_header(&jpeg, TRUE);
  check_size(jpeg.image_width, jpeg.image_height, name);
  jpeg.out_color_space = jpeg.num_components == 1 ? JCS_GRAYSCALE : JCS_RGB;
  jpeg_start_decompress(&jpeg);
  image.width = static_cast<int>(jpeg.output_width);
  image.height = static_cast<int>(jpeg.output_height);
  image.channels = jpeg.output_components;
  image.bits = 8;
  image.data8.resize(image.pixels() * static_cast<std::size_t>(image.channels));
  const std::size_t stride = static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.channels);
  while (jpeg.output_scanline < jpeg.output_height) {
    JSAMPROW row = image.data8.data() + jpeg.output_scanline * stride;
    jpeg_read_scanlines(&jpeg, &row, 1);
  }
  jpeg_finish_decompress(&jpeg);
  jpeg_destroy_decompress(&jpeg);
  return image;
}

// ---- TIFF ----------------------------------------------------------------------------------

struct TiffMemory {
  const std::uint8_t* data;
  std::size_t size;
  toff_t pos = 0;
};

thread_local std::string tiff_error;

Image decode_tiff(const std::uint8_t* data, std::size_t size, const std::string& name) {
  TIFFSetErrorHandler([](const char*, const char* fmt, va_list args) {
    char buffer[512];
    std::vsnprintf(buffer, sizeof(buffer), fmt, args);
    tiff_error = buffer;
  });
  TIFFSetWarningHandler(nullptr);
  tiff_error.clear();
  TiffMemory memory{data, size, 0};
  TIFF* tiff = TIFFClientOpen(
      name.c_str(), "rm", &memory,
      [](thandle_t h, tdata_t out, tsize_t n) -> tsize_t {
        auto* m = static_cast<TiffMemory*>(h);
        const auto available = static_cast<tsize_t>(m->size - std::min<std::size_t>(m->pos, m->size));
        const tsize_t count = std::min(n, available);
        std::memcpy(out, m->data + m->pos, static_cast<std::size_t>(count));
        m->pos += static_cast<toff_t>(count);
        return count;
      },
      [](thandle_t, tdata_t, tsize_t) -> tsize_t { return 0; },
      [](thandle_t h, toff_t offset, int whence) -> toff_t {
        auto* m = static_cast<TiffMemory*>(h);
        if (whence == SEEK_SET) m->pos = offset;
        if (whence == SEEK_CUR) m->pos += offset;
        if (whence == SEEK_END) m->pos = m->size + offset;
        return m->pos;
      },
      [](thandle_t) { return 0; },
      [](thandle_t h) -> toff_t { return static_cast<TiffMemory*>(h)->size; },
      [](thandle_t, tdata_t*, toff_t*) { return 0; }, [](thandle_t, tdata_t, toff_t) {});
  if (tiff == nullptr) throw FormatError(name + ": not a valid TIFF (" + tiff_error + ")");
  struct Closer {
    TIFF* t;
    ~Closer() { TIFFClose(t); }
  } closer{tiff};
  std::uint32_t width = 0, height = 0;
  std::uint16_t bits = 8, samples = 1, sample_format = SAMPLEFORMAT_UINT;
  TIFFGetField(tiff, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(tiff, TIFFTAG_IMAGELENGTH, &height);
  TIFFGetFieldDefaulted(tiff, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tiff, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(tiff, TIFFTAG_SAMPLEFORMAT, &sample_format);
  check_size(width, height, name);
  if ((bits != 8 && bits != 16) || samples < 1 || samples > 4 || sample_format != SAMPLEFORMAT_UINT) {
    throw FormatError(name + ": TIFF with " + std::to_string(bits) + "-bit samples x " +
                      std::to_string(samples) + " is not an 8- or 16-bit unsigned image");
  }
  std::uint16_t planar = PLANARCONFIG_CONTIG;
  TIFFGetFieldDefaulted(tiff, TIFFTAG_PLANARCONFIG, &planar);
  if (planar != PLANARCONFIG_CONTIG && samples > 1) {
    throw FormatError(name + ": planar (separate-plane) TIFF is not supported");
  }
  Image image;
  image.width = static_cast<int>(width);
  image.height = static_cast<int>(height);
  image.channels = samples;
  image.bits = bits;
  const std::size_t row = static_cast<std::size_t>(TIFFScanlineSize(tiff));
  const std::size_t expected = static_cast<std::size_t>(width) * samples * (bits / 8);
  if (row != expected) throw FormatError(name + ": unexpected TIFF scanline size");
  if (bits == 16) {
    image.data16.resize(image.pixels() * samples);
  } else {
    image.data8.resize(image.pixels() * samples);
  }
  for (std::uint32_t y = 0; y < height; ++y) {
    void* out = bits == 16 ? static_cast<void*>(image.data16.data() + static_cast<std::size_t>(y) * width * samples)
                           : static_cast<void*>(image.data8.data() + static_cast<std::size_t>(y) * width * samples);
    if (TIFFReadScanline(tiff, out, y, 0) < 0) {
      throw FormatError(name + ": TIFF row " + std::to_string(y) + " could not be read (" + tiff_error + ")");
    }
  }
  return image;
}

}  // namespace

Image decode_image(const std::uint8_t* data, std::size_t size, const std::string& name) {
  if (size == 0) throw FormatError(name + ": the file is empty (0 bytes)");
  if (size >= 8 && std::memcmp(data, "\x89PNG\r\n\x1a\n", 8) == 0) return decode_png(data, size, name);
  if (size >= 3 && data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff) return decode_jpeg(data, size, name);
  if (size >= 4 && (std::memcmp(data, "II*\0", 4) == 0 || std::memcmp(data, "MM\0*", 4) == 0)) {
    return decode_tiff(data, size, name);
  }
  throw FormatError(name + ": not a PNG, JPEG or TIFF image");
}

Image read_image(const std::string& path) {
  const detail::MappedFile file(path);
  return decode_image(reinterpret_cast<const std::uint8_t*>(file.data()), file.size(), path);
}

void write_png(const Image& image, const std::string& path) {
  if (image.width <= 0 || image.height <= 0) throw std::invalid_argument("write_png: empty image");
  if (!(image.channels == 1 || image.channels == 3 || image.channels == 4)) {
    throw std::invalid_argument("write_png: 1, 3 or 4 channels");
  }
  if (image.bits == 16 && image.channels != 1) throw std::invalid_argument("write_png: 16-bit grey only");
  const std::size_t values = image.pixels() * static_cast<std::size_t>(image.channels);
  if ((image.bits == 16 ? image.data16.size() : image.data8.size()) != values) {
    throw std::invalid_argument("write_png: the pixel buffer does not match the size");
  }
  std::string encoded;  // before setjmp, for the same reason as in decode_png
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw Error("libpng failed to encode " + path);
  }
  png_set_write_fn(
      png, &encoded,
      [](png_structp p, png_bytep data, png_size_t n) {
        static_cast<std::string*>(png_get_io_ptr(p))->append(reinterpret_cast<const char*>(data), n);
      },
      nullptr);
  const int color = image.channels == 1 ? PNG_COLOR_TYPE_GRAY
                    : image.channels == 3 ? PNG_COLOR_TYPE_RGB
                                          : PNG_COLOR_TYPE_RGBA;
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.width), static_cast<png_uint_32>(image.height),
               image.bits, color, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  if (image.bits == 16) png_set_swap(png);
  const std::size_t row = static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.channels) * (image.bits / 8);
  for (int y = 0; y < image.height; ++y) {
    const auto* base = image.bits == 16 ? reinterpret_cast<const std::uint8_t*>(image.data16.data())
                                        : image.data8.data();
    png_write_row(png, const_cast<png_bytep>(base + static_cast<std::size_t>(y) * row));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  detail::AtomicFile file(path);
  file.write(encoded);
  file.commit();
}

}  // namespace verdant::io
