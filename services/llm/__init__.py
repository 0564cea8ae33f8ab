"""The local model server: llama.cpp engines (llama-cpp-python's server) supervised as a tsnav service."""
