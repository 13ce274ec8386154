// Messages <-> the bytes on the wire, done by the service itself rather than by gRPC's
// generated handlers: with those, a request body that does not decode is answered
// UNIMPLEMENTED with an empty message (gRPC 1.51's callback handler), which tells the caller
// nothing. Here it is INVALID_ARGUMENT naming the expected message type.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/support/byte_buffer.h"
#include "grpcpp/support/proto_buffer_reader.h"
#include "grpcpp/support/proto_buffer_writer.h"

namespace equidiff::server {

template <class Message>
absl::Status DecodeRequest(const grpc::ByteBuffer& bytes, Message* out) {
  grpc::ByteBuffer copy(bytes);  // the reader consumes its buffer; the request is const
  grpc::ProtoBufferReader reader(&copy);
  if (!reader.status().ok() || !out->ParseFromZeroCopyStream(&reader))
    return absl::InvalidArgumentError(absl::StrCat("request body (", bytes.Length(), " bytes) is not a valid ",
                                                   Message::descriptor()->full_name(), " message"));
  return absl::OkStatus();
}

template <class Message>
grpc::ByteBuffer EncodeReply(const Message& message) {
  grpc::ByteBuffer out;
  bool own_buffer = false;
  (void)grpc::SerializationTraits<Message>::Serialize(message, &out, &own_buffer);
  return out;
}

}  // namespace equidiff::server
