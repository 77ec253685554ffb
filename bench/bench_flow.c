/* The flow benchmark as a meson benchmark: the same body as `veinmorph bench flow`. */
int vm_cli_bench_flow(int argc, char **argv);

int main(int argc, char **argv)
{
    return vm_cli_bench_flow(argc, argv);
}
