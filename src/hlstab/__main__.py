from hlstab.cli import main

main()
