from intentlab.cli import main

main()
