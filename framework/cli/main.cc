#include "framework/cli/commands.h"

int main(int argc, char** argv) { return marl::cli::main(argc, argv); }
