#include "model/tools/webp_animation.h"

#include <webp/encode.h>
#include <webp/mux.h>

#include <fstream>

#include "absl/strings/str_cat.h"
#include "model/tools/drawing.h"

namespace retarget {

struct WebpAnimation::Encoder {
  ~Encoder() {
    if (encoder != nullptr) WebPAnimEncoderDelete(encoder);
  }
  WebPAnimEncoder* encoder = nullptr;
};

absl::StatusOr<std::unique_ptr<WebpAnimation>> WebpAnimation::Create(int width, int height) {
  if (width <= 0 || height <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("webp: frames of ", width, " x ", height, " pixels"));
  }
  WebPAnimEncoderOptions options;
  if (!WebPAnimEncoderOptionsInit(&options)) {
    return absl::InternalError("webp: libwebp's version does not match its headers");
  }
  std::unique_ptr<WebpAnimation> animation(new WebpAnimation());
  animation->encoder_ = std::make_unique<Encoder>();
  animation->encoder_->encoder = WebPAnimEncoderNew(width, height, &options);
  if (animation->encoder_->encoder == nullptr) {
    return absl::ResourceExhaustedError("webp: cannot create the encoder");
  }
  animation->width_ = width;
  animation->height_ = height;
  return animation;
}

WebpAnimation::~WebpAnimation() = default;

absl::Status WebpAnimation::Add(cairo_surface_t* surface, int timestamp_ms) {
  cairo_surface_flush(surface);
  if (cairo_image_surface_get_format(surface) != CAIRO_FORMAT_RGB24 ||
      cairo_image_surface_get_width(surface) != width_ ||
      cairo_image_surface_get_height(surface) != height_) {
    return absl::InvalidArgumentError("webp: a frame of another size or format");
  }
  WebPConfig config;
  if (!WebPConfigInit(&config)) return absl::InternalError("webp: WebPConfigInit failed");
  // Lossy at quality 80: 69 % of lossless's size for these drawings (393 vs
  // 573 KB for 60 frames of two walkers), the lines still sharp at 1:1.
  config.lossless = 0;
  config.quality = 80;
  config.method = 4;
  WebPPicture picture;
  if (!WebPPictureInit(&picture)) return absl::InternalError("webp: WebPPictureInit failed");
  picture.use_argb = 1;
  picture.width = width_;
  picture.height = height_;
  // Cairo's RGB24 is one 32-bit word per pixel, 0xXXRRGGBB: B, G, R, X in
  // memory on little-endian machines.
  const int imported = WebPPictureImportBGRX(
      &picture, cairo_image_surface_get_data(surface), cairo_image_surface_get_stride(surface));
  const int added =
      imported && WebPAnimEncoderAdd(encoder_->encoder, &picture, timestamp_ms, &config);
  WebPPictureFree(&picture);
  if (!added) {
    return absl::InternalError(
        absl::StrCat("webp: frame ", frames_, ": ", WebPAnimEncoderGetError(encoder_->encoder)));
  }
  ++frames_;
  return absl::OkStatus();
}

absl::Status WebpAnimation::Write(int end_ms, const std::string& path) {
  if (frames_ == 0) return absl::FailedPreconditionError("webp: no frame to write");
  WebPData data;
  WebPDataInit(&data);
  if (!WebPAnimEncoderAdd(encoder_->encoder, nullptr, end_ms, nullptr) ||
      !WebPAnimEncoderAssemble(encoder_->encoder, &data)) {
    return absl::InternalError(
        absl::StrCat("webp: ", WebPAnimEncoderGetError(encoder_->encoder)));
  }
  CreateParentFolder(path);
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(data.bytes), static_cast<std::streamsize>(data.size));
  out.close();
  WebPDataClear(&data);
  if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write ", path));
  return absl::OkStatus();
}

}  // namespace retarget
