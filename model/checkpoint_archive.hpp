#pragma once
// The container check a checkpoint passes before libtorch reads it.
//
// A checkpoint is libtorch's zip archive. libtorch 1.13 does not verify the zip's CRC-32s, and its
// TorchScript reader (torch::serialize::InputArchive) dereferences wild pointers on some damaged
// bytes: the checkpoint fuzz harness (fuzz/checkpoint_fuzz.cpp) crashed it with a SIGSEGV inside
// ScriptTypeParser. So every member is read once here (libzip) and its CRC-32 checked, and a
// damaged file becomes a DataError naming the file and the member instead of a crash.
//
// This catches damage (a bad disk, a truncated copy, a flipped byte), not malice: a file crafted
// with correct CRCs reaches libtorch's reader, which is not hardened against hostile archives
// (neither is PyTorch's torch.load). Load checkpoints you or your colleagues wrote (README).
#include <string>

namespace pr::model {

/// Throws DataError (path, or path plus the member) unless `path` is a zip archive whose local and
/// central headers agree, whose every member matches its CRC-32, whose compressed members
/// (libtorch deflates its code and pickles, and stores tensors) inflate to at most 16 MiB each,
/// whose end record and zip64 end record say the same, and which is laid out as libtorch's reader
/// needs (one folder, a version record it reads): where that reader throws, it leaks.
void check_checkpoint_archive(const std::string& path);

}  // namespace pr::model
